//! Regenerate the built-in part meshes: `cargo run --release --example gen_parts -- tasks/parts`.

fn main() -> std::io::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "tasks/parts".to_string());
    for path in fitbench::cad::generate::write_builtin_parts(std::path::Path::new(&dir))? {
        println!("{}", path.display());
    }
    Ok(())
}
