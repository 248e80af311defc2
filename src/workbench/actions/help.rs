//! `help`: the commands and the parameters, with their current values.

use super::super::*;

/// `help`.
pub(super) fn help(state: &State) -> Result<Outcome, WorkbenchError> {
    Ok(Outcome::Help(HelpOutcome {
        commands: command::COMMANDS
            .iter()
            .map(|c| CommandHelp {
                usage: c.usage.to_string(),
                doc: c.doc.to_string(),
            })
            .collect(),
        params: PARAMS
            .iter()
            .map(|p| ParamHelp {
                name: p.name.to_string(),
                unit: p.unit.to_string(),
                range: p.range(),
                default: p.default_value(),
                value: state
                    .params
                    .get(p.name)
                    .unwrap_or_else(|_| p.default_value()),
                doc: p.doc.to_string(),
            })
            .collect(),
    }))
}
