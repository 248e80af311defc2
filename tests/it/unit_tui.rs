//! The TUI's geometry and data.

/// Feature edges and the camera (src/tui/view3d.rs).
mod view3d {
    use fitbench::cad::Mesh;
    use fitbench::tui::view3d::*;
    use nalgebra::Point3;

    use fitbench::cad::MeshGroup;

    fn cube() -> Mesh {
        let v: Vec<Point3<f64>> = (0..8)
            .map(|i| Point3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
            .collect();
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let mut t = Vec::new();
        for q in quads {
            t.push([q[0], q[1], q[2]]);
            t.push([q[0], q[2], q[3]]);
        }
        Mesh {
            vertices: v,
            groups: vec![MeshGroup {
                name: String::new(),
                start: 0,
                end: t.len(),
            }],
            triangles: t,
        }
    }

    #[test]
    fn a_cube_has_twelve_feature_edges() {
        // The diagonals of the faces are flat edges and must not be drawn.
        assert_eq!(feature_edges(&cube(), 20.0).len(), 12);
    }

    #[test]
    fn two_cubes_sharing_a_face_draw_as_one_box() {
        // A 2 x 1 x 1 box made of two unit cubes, each with its own vertices: the shared face
        // is inside and must vanish, leaving the box's 12 edges (its long edges split in two,
        // so 4 + 4 + 4 * 2 = 16 segments) and no edge around the interface square.
        let a = cube();
        let mut m = cube();
        let n = m.vertices.len() as u32;
        m.vertices
            .extend(a.vertices.iter().map(|p| Point3::new(p.x + 1.0, p.y, p.z)));
        m.triangles
            .extend(a.triangles.iter().map(|t| [t[0] + n, t[1] + n, t[2] + n]));
        let e = feature_edges(&m, 20.0);
        assert_eq!(e.len(), 16);
        let on_interface = |p: &Point3<f64>| (p.x - 1.0).abs() < 1e-12;
        // Segments lying in the plane x = 1 would be the interface square's sides.
        assert!(!e.iter().any(|[p, q]| on_interface(p) && on_interface(q)));
    }

    #[test]
    fn projection_is_orthographic_and_orbits_about_the_target() {
        let mut c = Camera {
            target: Point3::origin(),
            yaw: 0.0,
            pitch: 0.0,
            zoom: 1.0,
        };
        // Looking along +y: x is to the right, z is up.
        assert_eq!(c.project(&Point3::new(1.0, 0.0, 0.0)), (1.0, 0.0));
        assert_eq!(c.project(&Point3::new(0.0, 0.0, 1.0)), (0.0, 1.0));
        // Depth does not change the picture.
        assert_eq!(
            c.project(&Point3::new(0.3, 5.0, 0.2)),
            c.project(&Point3::new(0.3, -5.0, 0.2))
        );
        // From straight above (pitch 90 deg), y points up on screen.
        c.pitch = std::f64::consts::FRAC_PI_2;
        let (x, y) = c.project(&Point3::new(0.0, 1.0, 0.0));
        assert!(x.abs() < 1e-12 && (y - 1.0).abs() < 1e-12, "{x} {y}");
        c.orbit(0.0, 1.0);
        assert!(c.pitch <= 1.48);
        c.zoom(1e-9);
        assert_eq!(c.zoom, Camera::ZOOM_RANGE.1);
        // The fit keeps the farthest point inside with its margin, and the box's aspect (a
        // cell is twice as tall as wide): a 40 x 10 box is twice as wide as tall.
        c.zoom = 1.0;
        let pts = [(0.3, 0.0), (0.1, -0.02)];
        let (x, y) = c.fit(pts.into_iter(), 40, 10);
        let close =
            |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12;
        assert!(
            close(x, [0.09, 0.31]) && close(y, [-0.065, 0.045]),
            "{x:?} {y:?}"
        );
        // Zoom 2 halves the view about the same centre.
        c.zoom(0.5);
        let (x2, _) = c.fit(pts.into_iter(), 40, 10);
        assert!(close(x2, [0.145, 0.255]), "{x2:?}");
    }
}

/// View data (src/tui/data.rs).
mod data {
    use fitbench::tui::data::*;
    use nalgebra::Point3;

    #[test]
    fn a_reference_becomes_plan_points_in_order() {
        let r = fitbench::plan::Reference {
            dt: 0.05,
            t_traj: 2,
            t_final: 1,
            q: vec![vec![0.0]; 3],
            qd: vec![vec![0.0]; 3],
            ee: vec![
                [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0],
                [0.0; 9],
                [-1.0; 9],
            ],
            insertion_start: 1,
        };
        let p = PlanData::from_reference(&r);
        assert_eq!(p.ee.len(), 3);
        assert_eq!(p.ee[0][1], Point3::new(4.0, 5.0, 6.0));
        assert_eq!(p.ee[0][2], Point3::new(7.0, 8.0, 9.0));
        assert_eq!(p.ee[2][0], Point3::new(-1.0, -1.0, -1.0));
        assert_eq!((p.t_traj, p.dt), (2, 0.05));
    }
}

/// The header's job time (src/tui/views.rs).
mod job_time {
    use fitbench::tui::views::elapsed_and_left;
    use fitbench::workbench::Progress;

    #[test]
    fn the_estimate_is_the_phase_rate_so_far() {
        let p = |done, total| Progress {
            phase: "ilqg".into(),
            done,
            total,
            message: String::new(),
            train: None,
            map: None,
        };
        assert_eq!(elapsed_and_left(5.0, 5.0, None), "5 s");
        assert_eq!(
            elapsed_and_left(5.0, 5.0, Some(&p(0, 10))),
            "5 s",
            "no rate yet"
        );
        // 2 of 10 units in 20 s of this phase: 80 s left.
        assert_eq!(
            elapsed_and_left(65.0, 20.0, Some(&p(2, 10))),
            "1 min 05 s, ~1 min 20 s left in ilqg"
        );
        assert_eq!(
            elapsed_and_left(3725.0, 1.0, Some(&p(10, 10))),
            "1 h 02 min"
        );
    }
}
