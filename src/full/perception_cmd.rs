//! `aquabot bench localisation` and `aquabot calibrate`.

use std::path::Path;
use std::process::ExitCode;

use crate::cli::{CliError, CliResult};

/// Reads `9x6` as (9, 6).
fn parse_pattern(s: &str) -> Option<(usize, usize)> {
    let (a, b) = s.split_once(['x', 'X'])?;
    let (a, b) = (a.trim().parse().ok()?, b.trim().parse().ok()?);
    (a >= 2 && b >= 2).then_some((a, b))
}

pub fn calibrate_intrinsics(pattern: &str, square_m: f64, out: &Path, images: &[std::path::PathBuf]) -> CliResult {
    use aquabot_perception::calib::{calibrate_intrinsics, find_chessboard, save_intrinsics, BoardGeometry};
    let Some(inner_corners) = parse_pattern(pattern) else {
        return Err(CliError::BadInput(format!(
            "error: --pattern: expected inner corners as COLSxROWS (each >= 2), e.g. 9x6, got `{pattern}`"
        )));
    };
    if !(square_m.is_finite() && square_m > 0.0) {
        return Err(CliError::bad(format!("--square-m must be > 0, got {square_m}")));
    }
    let board = BoardGeometry { inner_corners, square_m };
    let mut views = Vec::new();
    let mut size = None;
    for path in images {
        let bytes = std::fs::read(path).map_err(|e| CliError::bad(format!("{}: {e}", path.display())))?;
        let (w, h, rgb) = match aquabot_perception::decode_image(&bytes) {
            Ok(img) => img,
            Err(e) => {
                return Err(CliError::bad(format!("{}: {e}", path.display())));
            }
        };
        if *size.get_or_insert((w, h)) != (w, h) {
            return Err(CliError::BadInput(format!(
                "error: {}: {w}x{h}, the first image is {:?}: one camera at a time",
                path.display(),
                size
            )));
        }
        match find_chessboard(w, h, &rgb, &board) {
            Ok(Some(corners)) => views.push(corners),
            Ok(None) => println!("no {pattern} board in {}", path.display()),
            Err(e) => {
                return Err(CliError::failed(format!("{}: {e}", path.display())));
            }
        }
    }
    println!("found the board in {} of {} images", views.len(), images.len());
    let Some((w, h)) = size else {
        return Err(CliError::bad("no image could be read: nothing to calibrate"));
    };
    let calib = calibrate_intrinsics(&views, &board, w, h).map_err(CliError::failed)?;
    save_intrinsics(out, &calib).map_err(CliError::failed)?;
    let k = &calib.intrinsics.camera_matrix;
    println!(
        "fx {:.2} fy {:.2} cx {:.2} cy {:.2} px, distortion {:?}, RMS reprojection {:.3} px",
        k[(0, 0)],
        k[(1, 1)],
        k[(0, 2)],
        k[(1, 2)],
        calib.intrinsics.dist_coeffs.map(|d| (d * 1e4).round() / 1e4),
        calib.rms_px
    );
    println!("wrote {}", out.display());
    Ok(ExitCode::SUCCESS)
}

pub fn calibrate_rig(views: &Path, out_dir: &Path) -> CliResult {
    use aquabot_perception::rig::{calibrate_rig, save_pool_camera, Survey};
    let survey: Survey = match aquabot_spec::load_data(views) {
        Ok(s) => s,
        Err(e) => {
            return Err(CliError::BadInput(e.to_string()));
        }
    };
    if let Some(problem) = survey_problem(&survey) {
        return Err(CliError::BadInput(format!("{}: {problem}", views.display())));
    }
    let dir = views.parent().unwrap_or(Path::new("."));
    let fits = calibrate_rig(&survey, dir).map_err(CliError::failed)?;
    std::fs::create_dir_all(out_dir)
        .map_err(|e| CliError::failed(format!("cannot create {}: {e}", out_dir.display())))?;
    for (cam, fit) in &fits {
        let path = out_dir.join(format!("{}.yaml", cam.name));
        save_pool_camera(&path, cam, fit).map_err(CliError::failed)?;
        println!(
            "{}: eye at [{:.3}, {:.3}, {:.3}] m, {} corners from {} views, RMS reprojection {:.3} px -> {}",
            cam.name,
            cam.eye_m.x,
            cam.eye_m.y,
            cam.eye_m.z,
            fit.points,
            fit.views,
            fit.rms_px,
            path.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// What is wrong with a survey beyond its types, if anything.
fn survey_problem(s: &aquabot_perception::rig::Survey) -> Option<String> {
    if !(s.target.side_m > 0.0 && s.target.side_m.is_finite()) {
        return Some(format!("target.side_m must be > 0, got {}", s.target.side_m));
    }
    if s.target.id >= aquabot_spec::rig::MARKER_IDS {
        return Some(format!("target.id: DICT_4X4_50 has ids 0..49, got {}", s.target.id));
    }
    if s.cameras.is_empty() {
        return Some("cameras: name at least one camera".into());
    }
    for (i, v) in s.views.iter().enumerate() {
        if let Some(unknown) = v.images.keys().find(|k| !s.cameras.contains_key(*k)) {
            return Some(format!("views[{i}].images: camera `{unknown}` is not under `cameras`"));
        }
    }
    None
}

pub fn sim_survey(task: &Path, out: &Path, views: usize, seed: u64) -> CliResult {
    let task = aquabot_spec::load_task(task).map_err(|e| CliError::BadInput(e.to_string()))?;
    match aquabot_backends::write_sim_survey(&task.spec.scene, out, views, seed) {
        Ok(path) => {
            println!("wrote {views} views of 2 cameras; next: aquabot calibrate rig {} --out-dir DIR", path.display());
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => Err(CliError::failed(e)),
    }
}

pub fn calibrate_jaws(out: &Path, max_value: Option<u8>, max_chroma: Option<u8>, samples: &[String]) -> CliResult {
    use aquabot_perception::gripper::{JawGauge, DEFAULT_MAX_CHROMA, DEFAULT_MAX_VALUE};
    let (max_value, max_chroma) = (max_value.unwrap_or(DEFAULT_MAX_VALUE), max_chroma.unwrap_or(DEFAULT_MAX_CHROMA));
    let mut frames = Vec::with_capacity(samples.len());
    for s in samples {
        let parsed = s.rsplit_once('=').and_then(|(p, o)| o.trim().parse::<f64>().ok().map(|o| (p, o)));
        let Some((path, opening)) = parsed.filter(|(_, o)| (0.0..=1.0).contains(o)) else {
            return Err(CliError::BadInput(format!(
                "error: `{s}`: expected IMAGE=OPENING with the opening in [0, 1], e.g. open.png=1"
            )));
        };
        let decoded = std::fs::read(path)
            .map_err(|e| e.to_string())
            .and_then(|b| aquabot_perception::decode_image(&b).map_err(|e| e.to_string()));
        let (width, height, rgb) = match decoded {
            Ok(img) => img,
            Err(e) => {
                return Err(CliError::bad(format!("{path}: {e}")));
            }
        };
        let frame = aquabot_robot::Frame {
            camera: aquabot_robot::CameraId::Front,
            width,
            height,
            rgb,
            captured_s: 0.0,
            available_s: 0.0,
        };
        frames.push((frame, opening));
    }
    let refs: Vec<(&aquabot_robot::Frame, f64)> = frames.iter().map(|(f, o)| (f, *o)).collect();
    let gauge = JawGauge::calibrate(&refs, max_value, max_chroma).map_err(CliError::failed)?;
    gauge.save(out).map_err(CliError::failed)?;
    println!(
        "{} images, {} rows, opening = {:.3} + {:.3} x gap, RMS {:.3}; wrote {}",
        frames.len(),
        gauge.rows.len(),
        gauge.offset,
        gauge.gain,
        gauge.rms,
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

pub fn rig_check(rig: &Path, seconds: f64, json: bool) -> CliResult {
    let rig = aquabot_spec::load_rig(rig).map_err(|e| CliError::BadInput(e.to_string()))?;
    let check = aquabot_perception::rig::check_rig(&rig, seconds).map_err(CliError::failed)?;
    if json {
        println!("{}", serde_json::to_string(&check).unwrap_or_default());
    } else {
        for c in &check.cameras {
            println!(
                "{}: {} ({} frames, {} dropped, {:.1} ms decode latency, marker in {})",
                c.name, c.source, c.frames, c.dropped, c.mean_latency_ms, c.marker_seen
            );
        }
        if let Some(p) = check.fixes.iter().rev().find_map(|f| f.position_m) {
            println!("last fix: marker at [{:.3}, {:.3}, {:.3}] m", p[0], p[1], p[2]);
        }
        println!("{} fixes: {} good, {} degraded, {} none", check.fixes.len(), check.good, check.degraded, check.none);
    }
    if check.good > 0 {
        Ok(ExitCode::SUCCESS)
    } else {
        Err(CliError::CheckFailed)
    }
}
