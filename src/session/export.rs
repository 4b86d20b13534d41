//! A solution in the forms robot software reads: JSON with the 4×4 transform and quaternion,
//! YAML, a URDF robot, a ROS 2 static transform (command line or parameters file), and
//! Autoware's `sensor_kit_calibration.yaml`.
//!
//! The transform maps child (radar) coordinates into the parent (LiDAR) frame,
//! p_parent = R p_child + t. The calibration is planar: it estimates x, y and yaw; roll and
//! pitch are 0 by construction of the bird's-eye view, and z is the configured mounting
//! height (`export.child_z_m`) or, without one, 0 — every format says which.

use serde::{Deserialize, Serialize};

#[cfg(test)]
use crate::store::model::{ExportConfig, valid_frame};

/// An export format, as named in `?format=`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Json,
    Yaml,
    Urdf,
    /// `ros2 run tf2_ros static_transform_publisher …` as one command line.
    Tf,
    /// The same transform as a ROS 2 parameters file for static_transform_publisher.
    TfParams,
    /// Autoware's sensor_kit_calibration.yaml: `parent: {child: {x, y, z, roll, pitch, yaw}}`.
    Autoware,
}

impl Format {
    pub const ALL: [Format; 6] = [
        Format::Json,
        Format::Yaml,
        Format::Urdf,
        Format::Tf,
        Format::TfParams,
        Format::Autoware,
    ];

    pub fn parse(s: &str) -> Result<Format, String> {
        Format::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Format::ALL.iter().map(|f| f.name()).collect();
                format!("unknown format `{s}` ({})", names.join(", "))
            })
    }

    /// The name `?format=` and the export paths use.
    pub fn name(self) -> &'static str {
        match self {
            Format::Json => "json",
            Format::Yaml => "yaml",
            Format::Urdf => "urdf",
            Format::Tf => "tf",
            Format::TfParams => "tf-params",
            Format::Autoware => "autoware",
        }
    }

    pub fn media_type(self) -> &'static str {
        match self {
            Format::Json => "application/json",
            Format::Yaml | Format::TfParams | Format::Autoware => "application/yaml",
            Format::Urdf => "application/xml",
            Format::Tf => "text/plain; charset=utf-8",
        }
    }
}

/// The JSON answer of both doors: the latest solution with its transform in the forms a
/// JSON client uses.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Extrinsics {
    #[serde(flatten)]
    pub solution: crate::session::manager::SolutionView,
    pub transform: Transform,
}

/// What every export carries.
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    pub session: String,
    pub solution_id: i64,
    pub parent: String,
    pub child: String,
    pub x_m: f64,
    pub y_m: f64,
    /// Configured, not estimated; `None` writes 0 and says so.
    pub z_m: Option<f64>,
    pub yaw_rad: f64,
    pub rmse_m: f64,
    pub pass: bool,
    /// The verdict's checks that failed, by name.
    pub failed: Vec<String>,
    /// The radar receivers' calibration the solve estimated (array self-calibration), in the
    /// radar config's `rx_calibration` form, with its standard deviations and the fit chosen.
    pub rx_calibration: Option<RxCalibrationExport>,
}

/// What array self-calibration exports beside the extrinsic.
#[derive(Debug, Clone, PartialEq)]
pub struct RxCalibrationExport {
    pub receivers: Vec<crate::radar::config::RxCalibration>,
    pub sigma: Vec<crate::radar::config::RxCalibration>,
    /// `full` or `nonlinear`.
    pub model: &'static str,
}

/// The transform in the forms a JSON client uses, beside the solution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Transform {
    pub parent_frame: String,
    pub child_frame: String,
    /// [x, y, z] (m) of the child's origin in the parent frame.
    pub translation_m: [f64; 3],
    /// [x, y, z, w], the rotation child → parent.
    pub quaternion_xyzw: [f64; 4],
    /// [roll, pitch, yaw] (rad), fixed axes x, y, z (as URDF's `rpy` and tf2's Euler).
    pub rpy_rad: [f64; 3],
    /// Row-major homogeneous transform: p_parent = M · [p_child, 1].
    pub matrix: [[f64; 4]; 4],
    /// The parameters the calibration estimated; the others are 0 or configured.
    pub estimated: Vec<String>,
    /// `configured` (export.child_z_m) or `assumed_zero`.
    pub z_source: String,
    /// `pass` or `fail`, as the solution's verdict.
    pub verdict: String,
}

impl Pose {
    pub fn z(&self) -> f64 {
        self.z_m.unwrap_or(0.0)
    }

    pub fn z_source(&self) -> &'static str {
        if self.z_m.is_some() {
            "configured"
        } else {
            "assumed_zero"
        }
    }

    pub fn verdict(&self) -> &'static str {
        if self.pass { "pass" } else { "fail" }
    }

    /// [x, y, z, w] of a rotation about z by yaw.
    pub fn quaternion(&self) -> [f64; 4] {
        let h = self.yaw_rad / 2.0;
        [0.0, 0.0, h.sin(), h.cos()]
    }

    pub fn matrix(&self) -> [[f64; 4]; 4] {
        let (s, c) = self.yaw_rad.sin_cos();
        [
            [c, -s, 0.0, self.x_m],
            [s, c, 0.0, self.y_m],
            [0.0, 0.0, 1.0, self.z()],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    pub fn transform(&self) -> Transform {
        Transform {
            parent_frame: self.parent.clone(),
            child_frame: self.child.clone(),
            translation_m: [self.x_m, self.y_m, self.z()],
            quaternion_xyzw: self.quaternion(),
            rpy_rad: [0.0, 0.0, self.yaw_rad],
            matrix: self.matrix(),
            estimated: ESTIMATED.iter().map(|s| s.to_string()).collect(),
            z_source: self.z_source().into(),
            verdict: self.verdict().into(),
        }
    }

    /// One line for comments: the verdict (with what failed), what was estimated, where z
    /// came from.
    fn provenance(&self) -> String {
        let verdict = if self.pass {
            "pass".to_string()
        } else {
            format!("FAIL ({})", self.failed.join(", "))
        };
        let z = match self.z_m {
            Some(_) => "z configured (export.child_z_m)",
            None => "z not estimated and not configured: written as 0 (set export.child_z_m)",
        };
        format!(
            "CalTag session {}, solution {}: verdict {verdict}; estimated x, y, yaw; roll and pitch 0; {z}",
            self.session, self.solution_id
        )
    }
}

/// What a planar calibration estimates.
pub const ESTIMATED: [&str; 3] = ["x", "y", "yaw"];

/// The text forms (`Json` is the API's own JSON and not rendered here).
pub fn render(format: Format, p: &Pose) -> String {
    match format {
        Format::Json | Format::Yaml => yaml(p),
        Format::Urdf => urdf(p),
        Format::Tf => tf_command(p),
        Format::TfParams => tf_params(p),
        Format::Autoware => autoware(p),
    }
}

fn yaml(p: &Pose) -> String {
    let [qx, qy, qz, qw] = p.quaternion();
    let failed = p.failed.join(", ");
    format!(
        "# {prov}\n\
         # p_parent = R p_child + t (metres, radians)\n\
         session: {session}\n\
         solution_id: {id}\n\
         verdict: {verdict}\n\
         failed_checks: [{failed}]\n\
         parent_frame: {parent}\n\
         child_frame: {child}\n\
         estimated: [x, y, yaw]\n\
         z_source: {z_source}\n\
         translation: {{x: {x}, y: {y}, z: {z}}}\n\
         rotation: {{roll: 0.0, pitch: 0.0, yaw: {yaw}}}\n\
         quaternion: {{x: {qx}, y: {qy}, z: {qz}, w: {qw}}}\n\
         rmse_m: {rmse}\n",
        prov = p.provenance(),
        session = p.session,
        id = p.solution_id,
        verdict = p.verdict(),
        parent = p.parent,
        child = p.child,
        z_source = p.z_source(),
        x = p.x_m,
        y = p.y_m,
        z = p.z(),
        yaw = p.yaw_rad,
        rmse = p.rmse_m,
    ) + &rx_yaml(p)
}

/// The estimated receiver calibration as YAML, ready for a radar config's `rx_calibration`.
fn rx_yaml(p: &Pose) -> String {
    let Some(rx) = &p.rx_calibration else {
        return String::new();
    };
    let mut out = format!(
        "# array self-calibration ({} fit): paste as the radar config's rx_calibration\n\
         rx_calibration:\n",
        rx.model
    );
    for r in &rx.receivers {
        out += &format!("  - {{gain: {}, phase_rad: {}}}\n", r.gain, r.phase_rad);
    }
    out += "rx_calibration_sigma:\n";
    for r in &rx.sigma {
        out += &format!("  - {{gain: {}, phase_rad: {}}}\n", r.gain, r.phase_rad);
    }
    out
}

fn urdf(p: &Pose) -> String {
    format!(
        "<?xml version=\"1.0\"?>\n\
         <!-- {prov} -->\n\
         <robot name=\"caltag_{session}\">\n  \
         <link name=\"{parent}\"/>\n  \
         <link name=\"{child}\"/>\n  \
         <joint name=\"{parent}_to_{child}\" type=\"fixed\">\n    \
         <parent link=\"{parent}\"/>\n    \
         <child link=\"{child}\"/>\n    \
         <origin xyz=\"{x} {y} {z}\" rpy=\"0 0 {yaw}\"/>\n  \
         </joint>\n\
         </robot>\n",
        prov = p.provenance().replace("--", "- -"),
        session = p.session,
        parent = p.parent,
        child = p.child,
        x = p.x_m,
        y = p.y_m,
        z = p.z(),
        yaw = p.yaw_rad,
    )
}

fn tf_command(p: &Pose) -> String {
    let [qx, qy, qz, qw] = p.quaternion();
    format!(
        "# {prov}\n\
         ros2 run tf2_ros static_transform_publisher --x {x} --y {y} --z {z} \
         --qx {qx} --qy {qy} --qz {qz} --qw {qw} --frame-id {parent} --child-frame-id {child}\n",
        prov = p.provenance(),
        x = p.x_m,
        y = p.y_m,
        z = p.z(),
        parent = p.parent,
        child = p.child,
    )
}

fn tf_params(p: &Pose) -> String {
    let [qx, qy, qz, qw] = p.quaternion();
    format!(
        "# {prov}\n\
         # ros2 run tf2_ros static_transform_publisher --ros-args --params-file THIS_FILE\n\
         /**:\n  \
         ros__parameters:\n    \
         translation:\n      x: {x}\n      y: {y}\n      z: {z}\n    \
         rotation:\n      x: {qx}\n      y: {qy}\n      z: {qz}\n      w: {qw}\n    \
         frame_id: {parent}\n    \
         child_frame_id: {child}\n",
        prov = p.provenance(),
        x = p.x_m,
        y = p.y_m,
        z = p.z(),
        parent = p.parent,
        child = p.child,
    )
}

fn autoware(p: &Pose) -> String {
    format!(
        "# {prov}\n\
         {parent}:\n  \
         {child}:\n    \
         x: {x}\n    y: {y}\n    z: {z}\n    roll: 0.0\n    pitch: 0.0\n    yaw: {yaw}\n",
        prov = p.provenance(),
        parent = p.parent,
        child = p.child,
        x = p.x_m,
        y = p.y_m,
        z = p.z(),
        yaw = p.yaw_rad,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose() -> Pose {
        Pose {
            session: "s1".into(),
            solution_id: 3,
            parent: "base_lidar".into(),
            child: "front_radar".into(),
            x_m: 0.125,
            y_m: -0.5,
            z_m: Some(-1.25),
            yaw_rad: 0.0625,
            rmse_m: 0.002,
            pass: false,
            failed: vec!["rmse_m".into()],
            rx_calibration: None,
        }
    }

    #[test]
    fn every_text_form_carries_the_pose_frames_and_verdict() {
        let p = pose();
        for f in [
            Format::Yaml,
            Format::Urdf,
            Format::Tf,
            Format::TfParams,
            Format::Autoware,
        ] {
            let t = render(f, &p);
            for n in [
                "0.125",
                "-0.5",
                "-1.25",
                "base_lidar",
                "front_radar",
                "FAIL (rmse_m)",
            ] {
                assert!(t.contains(n), "{f:?} lacks {n}: {t}");
            }
        }
        assert!(render(Format::Yaml, &p).contains("\nverdict: fail\n"));
        assert!(render(Format::Urdf, &p).contains("xyz=\"0.125 -0.5 -1.25\" rpy=\"0 0 0.0625\""));
        assert!(
            render(Format::Tf, &p).contains("--frame-id base_lidar --child-frame-id front_radar")
        );
        assert!(Format::parse("xml").unwrap_err().contains("autoware"));
    }

    #[test]
    fn the_quaternion_and_matrix_are_the_same_rotation() {
        let p = pose();
        let [qx, qy, qz, qw] = p.quaternion();
        assert!(((qx * qx + qy * qy + qz * qz + qw * qw) - 1.0).abs() < 1e-15);
        // The rotation matrix of a unit quaternion, against the matrix's upper 3×3.
        let r = [
            [
                1.0 - 2.0 * (qy * qy + qz * qz),
                2.0 * (qx * qy - qz * qw),
                2.0 * (qx * qz + qy * qw),
            ],
            [
                2.0 * (qx * qy + qz * qw),
                1.0 - 2.0 * (qx * qx + qz * qz),
                2.0 * (qy * qz - qx * qw),
            ],
            [
                2.0 * (qx * qz - qy * qw),
                2.0 * (qy * qz + qx * qw),
                1.0 - 2.0 * (qx * qx + qy * qy),
            ],
        ];
        let m = p.matrix();
        for i in 0..3 {
            for j in 0..3 {
                assert!((r[i][j] - m[i][j]).abs() < 1e-15, "{i},{j}");
            }
        }
        assert_eq!([m[0][3], m[1][3], m[2][3]], [0.125, -0.5, -1.25]);
    }

    #[test]
    fn without_a_mounting_height_z_is_zero_and_says_so() {
        let p = Pose {
            z_m: None,
            ..pose()
        };
        assert_eq!(p.transform().z_source, "assumed_zero");
        assert!(render(Format::Yaml, &p).contains("z_source: assumed_zero"));
        assert!(render(Format::Autoware, &p).contains("not estimated and not configured"));
    }

    #[test]
    fn frame_names_are_what_tf2_and_urdf_take() {
        for ok in ["lidar", "base_link", "sensor_kit/lidar.top", "a-b"] {
            valid_frame(ok).unwrap();
        }
        for bad in ["", "/lidar", "a b", "a\"b", "<x>", "a:b"] {
            assert!(valid_frame(bad).is_err(), "{bad:?}");
        }
        let mut c = ExportConfig::default();
        c.validate().unwrap();
        c.child_frame = "lidar".into();
        assert!(c.validate().is_err());
    }

    #[test]
    fn each_form_is_served_as_the_type_its_readers_take() {
        let want = [
            (Format::Json, "application/json"),
            (Format::Yaml, "application/yaml"),
            (Format::Urdf, "application/xml"),
            (Format::Tf, "text/plain; charset=utf-8"),
            (Format::TfParams, "application/yaml"),
            (Format::Autoware, "application/yaml"),
        ];
        for (f, media_type) in want {
            assert_eq!(f.media_type(), media_type, "{f:?}");
            assert_eq!(Format::parse(f.name()), Ok(f));
        }
    }

    #[test]
    fn an_array_self_calibration_exports_as_a_radar_config_takes_it() {
        use crate::radar::config::RxCalibration;
        let rx = |gain, phase_rad| RxCalibration { gain, phase_rad };
        let p = Pose {
            rx_calibration: Some(RxCalibrationExport {
                receivers: vec![rx(1.0, 0.0), rx(0.875, -0.25), rx(1.125, 0.5)],
                sigma: vec![rx(0.0, 0.0), rx(0.01, 0.02), rx(0.015, 0.03)],
                model: "nonlinear",
            }),
            ..pose()
        };
        let text = render(Format::Yaml, &p);
        assert!(text.contains("(nonlinear fit)"), "{text}");
        #[derive(serde::Deserialize)]
        struct Export {
            session: String,
            rx_calibration: Vec<RxCalibration>,
            rx_calibration_sigma: Vec<RxCalibration>,
        }
        let back: Export = yaml_serde::from_str(&text).unwrap();
        let want = p.rx_calibration.as_ref().unwrap();
        assert_eq!(back.session, "s1");
        assert_eq!(back.rx_calibration, want.receivers);
        assert_eq!(back.rx_calibration_sigma, want.sigma);
        assert!(!render(Format::Yaml, &pose()).contains("rx_calibration"));
    }
}
