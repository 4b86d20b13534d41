//! A solution in the forms robot software reads: YAML, a URDF joint, a ROS 2 static transform.
//!
//! The transform maps radar coordinates into the LiDAR frame, p_lidar = R(yaw) p_radar + t,
//! so the LiDAR is the parent frame and the radar the child.

/// An export format, as named in `?format=`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Json,
    Yaml,
    Urdf,
    Tf,
}

impl Format {
    pub fn parse(s: &str) -> Result<Format, String> {
        match s {
            "json" => Ok(Format::Json),
            "yaml" => Ok(Format::Yaml),
            "urdf" => Ok(Format::Urdf),
            "tf" => Ok(Format::Tf),
            other => Err(format!("unknown format `{other}` (json, yaml, urdf, tf)")),
        }
    }

    pub fn media_type(self) -> &'static str {
        match self {
            Format::Json => "application/json",
            Format::Yaml => "application/yaml",
            Format::Urdf => "application/xml",
            Format::Tf => "text/plain; charset=utf-8",
        }
    }
}

/// What the text exports carry.
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    pub session: String,
    pub solution_id: i64,
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    pub rmse_m: f64,
    pub pass: bool,
}

/// The text forms (`Json` is the API's own JSON and not rendered here).
pub fn render(format: Format, p: &Pose) -> String {
    let Pose {
        session,
        solution_id,
        x_m: x,
        y_m: y,
        yaw_rad: yaw,
        rmse_m: rmse,
        pass,
    } = p;
    let verdict = if *pass { "pass" } else { "fail" };
    match format {
        Format::Json | Format::Yaml => format!(
            "# CalTag extrinsic: p_lidar = R(yaw) p_radar + t (metres, radians)\n\
             session: {session}\nsolution_id: {solution_id}\nverdict: {verdict}\n\
             parent_frame: lidar\nchild_frame: radar\n\
             translation: {{x: {x}, y: {y}, z: 0.0}}\n\
             rotation: {{roll: 0.0, pitch: 0.0, yaw: {yaw}}}\nrmse_m: {rmse}\n"
        ),
        Format::Urdf => format!(
            "<!-- CalTag session {session}, solution {solution_id} ({verdict}) -->\n\
             <joint name=\"lidar_to_radar\" type=\"fixed\">\n  <parent link=\"lidar\"/>\n  \
             <child link=\"radar\"/>\n  <origin xyz=\"{x} {y} 0\" rpy=\"0 0 {yaw}\"/>\n</joint>\n"
        ),
        Format::Tf => format!(
            "# CalTag session {session}, solution {solution_id} ({verdict})\n\
             # Command:\n\
             ros2 run tf2_ros static_transform_publisher --x {x} --y {y} --z 0 \
             --roll 0 --pitch 0 --yaw {yaw} --frame-id lidar --child-frame-id radar\n\
             # Launch parameters (static_transform_publisher node):\n\
             # static_transform_publisher:\n\
             #   ros__parameters:\n\
             #     x: {x}\n#     y: {y}\n#     z: 0.0\n\
             #     roll: 0.0\n#     pitch: 0.0\n#     yaw: {yaw}\n\
             #     frame_id: lidar\n#     child_frame_id: radar\n"
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_text_form_carries_the_pose() {
        let p = Pose {
            session: "s1".into(),
            solution_id: 3,
            x_m: 0.125,
            y_m: -0.5,
            yaw_rad: 0.0625,
            rmse_m: 0.002,
            pass: true,
        };
        for f in [Format::Yaml, Format::Urdf, Format::Tf] {
            let t = render(f, &p);
            for n in ["0.125", "-0.5", "0.0625"] {
                assert!(t.contains(n), "{f:?}: {t}");
            }
        }
        assert!(render(Format::Urdf, &p).contains("xyz=\"0.125 -0.5 0\""));
        assert!(render(Format::Tf, &p).contains("--yaw 0.0625 --frame-id lidar"));
        assert!(Format::parse("xml").is_err());
    }
}
