//! `aquabot report` on a store built by real campaigns (the scripted expert on the simulator):
//! the figures decode at the documented size, the Markdown and the terminal hold the numbers an
//! independent SQL query gives, STUDY arguments restrict the report, and bad input is exit 2.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::*;

/// The studies the shared store holds, each made by `aquabot run`.
const BASELINE: &str = "t_expert_baseline";
const VARIANTS: &str = "t_variants";
const SELF_LEARNING: &str = "t_self_learning";
const SWEEP: &str = "t_sweep";
const TRANSFER: &str = "t_transfer";

fn experiments(task: &Path) -> Vec<(&'static str, String)> {
    let task = task.display();
    vec![
        (
            BASELINE,
            format!("name: {BASELINE}\nkind: evaluate\ntask: {task}\nepisodes: 2\nseed: 11\nparams: {{surge: 1.0, sway: 1.0, heave: 1.0, yaw: 1.0, pitch: 1.0}}\n"),
        ),
        (
            VARIANTS,
            format!(
                "name: {VARIANTS}\nkind: evaluate\ntask: {task}\nepisodes: 2\nseed: 12\nvariants:\n  \
                 - {{name: slow, policy: {{kind: scripted_expert, skill: grasp, target: rock, cruise_fraction: 0.2}}}}\n  \
                 - {{name: brisk, policy: {{kind: scripted_expert, skill: grasp, target: rock, cruise_fraction: 0.35}}}}\n"
            ),
        ),
        (
            SELF_LEARNING,
            format!("name: {SELF_LEARNING}\nkind: self_learning\ntask: {task}\nepisodes: 6\nseed: 13\nexploration: {{initial_random: 4}}\n"),
        ),
        (SWEEP, format!("name: {SWEEP}\nkind: sweep\ntask: {task}\nepisodes: 2\nseed: 14\ngrid: {{values: [1.0, 2.0]}}\n")),
        (
            TRANSFER,
            format!(
                "name: {TRANSFER}\nkind: transfer\ntask: {task}\nepisodes: 2\nseed: 15\nsource: {{study: {SELF_LEARNING}}}\ntasks: [{task}]\n"
            ),
        ),
    ]
}

/// The shared store, built once per test binary (about 20 simulated episodes).
fn store() -> &'static Path {
    static DB: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, db) = DB.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("report.db");
        for (name, text) in experiments(&repo().join("tasks/grasping.yaml")) {
            let exp = dir.path().join(format!("{name}.yaml"));
            std::fs::write(&exp, text).unwrap();
            let out = aquabot().arg("run").arg(&exp).arg("--db").arg(&db).output().unwrap();
            assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));
        }
        (dir, db)
    });
    db
}

/// Runs `aquabot report --db DB ARGS --out OUT`: (exit code, stdout, stderr).
fn report(db: &Path, args: &[&str], out: &Path) -> (i32, String, String) {
    let o = aquabot().arg("report").arg("--db").arg(db).args(args).arg("--out").arg(out).output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

/// Per (study, variant): (COMPLETE trials, successes, completion times of the successes), by
/// plain SQL on the file.
fn arms_by_sql(db: &Path) -> BTreeMap<(String, String), (usize, usize, Vec<f64>)> {
    let q = "SELECT s.study_name, COALESCE(a.variant, ''), a.success, a.completion_time_s
             FROM trials t JOIN studies s ON s.study_id = t.study_id JOIN aquabot_trials a ON a.trial_id = t.trial_id
             WHERE t.state = 'COMPLETE' ORDER BY t.trial_id";
    let r = rt().block_on(aquabot_store::query::run_read_only(db, q)).unwrap();
    let mut out: BTreeMap<(String, String), (usize, usize, Vec<f64>)> = BTreeMap::new();
    for row in r.rows {
        let cell = |i: usize| row[i].clone().unwrap_or_default();
        let e = out.entry((cell(0), cell(1))).or_default();
        e.0 += 1;
        if cell(2) == "1" {
            e.1 += 1;
            e.2.push(cell(3).parse().unwrap());
        }
    }
    out
}

fn mean_std(x: &[f64]) -> (f64, f64) {
    let m = x.iter().sum::<f64>() / x.len() as f64;
    (m, (x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / x.len() as f64).sqrt())
}

/// The one Markdown table row that starts with these cells.
fn row<'a>(md: &'a str, first_cells: &[&str]) -> &'a str {
    let prefix = format!("| {} |", first_cells.join(" | "));
    let rows: Vec<&str> = md.lines().filter(|l| l.starts_with(&prefix)).collect();
    assert_eq!(rows.len(), 1, "rows starting with `{prefix}` in:\n{md}");
    rows[0]
}

fn check_png(path: &Path) {
    let (w, h, rgb) = aquabot_perception::decode_png(path).unwrap();
    assert_eq!((w as u32, h as u32), aquabot_report::FIGURE_SIZE, "{}", path.display());
    let coloured = rgb.chunks(3).filter(|p| !(p[0] > 240 && p[1] > 240 && p[2] > 240)).count();
    assert!(coloured > 3000, "{}: only {coloured} non-white pixels", path.display());
}

fn check_svg(path: &Path) {
    let text = std::fs::read_to_string(path).unwrap();
    let (w, h) = aquabot_report::FIGURE_SIZE;
    assert!(text.trim_start().starts_with("<svg") && text.trim_end().ends_with("</svg>"), "{}", path.display());
    assert!(text.contains(&format!("width=\"{w}\"")) && text.contains(&format!("height=\"{h}\"")));
    assert!(text.matches("<polyline").count() + text.matches("<path").count() >= 2, "{}: no curves", path.display());
}

#[test]
fn report_writes_the_figures_and_the_tables_of_the_store() {
    let db = store();
    let before = std::fs::read(db).unwrap();
    let out = tempfile::tempdir().unwrap();
    let (code, stdout, stderr) = report(db, &[], out.path());
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(std::fs::read(db).unwrap(), before, "the report changed the store");

    for stem in [format!("{SELF_LEARNING}_learning_curve"), format!("{SWEEP}_efficiency")] {
        check_png(&out.path().join(format!("{stem}.png")));
        check_svg(&out.path().join(format!("{stem}.svg")));
        assert!(stdout.contains(&format!("{stem}.png")) && stdout.contains(&format!("{stem}.svg")), "{stdout}");
    }
    let md = std::fs::read_to_string(out.path().join("report.md")).unwrap();
    let arms = arms_by_sql(db);
    let cells = |study: &str, variant: &str| {
        let (n, s, times) = &arms[&(study.to_string(), variant.to_string())];
        assert!(*s > 0, "{study}/{variant}: no success to compare times with");
        let (m, sd) = mean_std(times);
        (format!("{s}/{n}"), format!("{m:.2}"), format!("{sd:.2}"))
    };

    // Table I: the expert baseline and both variants, with the counts and times SQL gives.
    assert!(md.contains("## Table I. Object grasping performance"), "{md}");
    for (study, variant, label) in [(BASELINE, "", "-"), (VARIANTS, "slow", "slow"), (VARIANTS, "brisk", "brisk")] {
        let (success, mean, std) = cells(study, variant);
        let r = row(&md, &[study, label, "grasping", "scripted_expert"]);
        assert!(r.ends_with(&format!("| {success} | {mean} | {std} |")), "{r} vs {success} {mean} {std}");
        for cell in [study, &success, &mean] {
            assert!(stdout.contains(cell), "terminal lacks {cell}:\n{stdout}");
        }
    }
    assert!(stdout.contains("Table I. Object grasping performance"));

    // Fig. 6 data: per grid point, by gain.
    for gain in ["1", "2"] {
        let label = format!("gain={gain}");
        let (n, s, times) = &arms[&(SWEEP.to_string(), label.clone())];
        let mean = if times.is_empty() { "-".to_string() } else { format!("{:.2}", mean_std(times).0) };
        let r = row(&md, &[SWEEP, &label, gain]);
        assert!(r.contains(&format!("| {s}/{n} | {mean} |")), "{r}");
    }

    // Table V: base and learned arms of the transfer, and the change between their means.
    let (b_success, b_mean, _) = cells(TRANSFER, "grasping/base");
    let (l_success, l_mean, _) = cells(TRANSFER, "grasping/learned");
    let (b, l): (f64, f64) = (b_mean.parse().unwrap(), l_mean.parse().unwrap());
    let b_exact = mean_std(&arms[&(TRANSFER.to_string(), "grasping/base".to_string())].2).0;
    let l_exact = mean_std(&arms[&(TRANSFER.to_string(), "grasping/learned".to_string())].2).0;
    let change = format!("{:+.1}%", 100.0 * (l_exact - b_exact) / b_exact);
    let r = row(&md, &[TRANSFER, "grasping", SELF_LEARNING]);
    assert!(r.contains(&format!("| {b_success} | {b:.2} | {l_success} | {l:.2} | {change} |")), "{r}");

    // Self-learning summary: COMPLETE trials, successes, the best time.
    let (n, s, times) = &arms[&(SELF_LEARNING.to_string(), String::new())];
    let best = times.iter().copied().fold(f64::INFINITY, f64::min);
    let r = row(&md, &[SELF_LEARNING, "grasping", "scripted_expert"]);
    assert!(r.contains(&format!("| {n} | {s}/{n} | {best:.2} |")), "{r}");

    // Fig. 5's reference lines: the single-setting evaluate study, not the one with variants.
    let fig5 = md.split(&format!("## Fig. 5. Learning curve of {SELF_LEARNING}")).nth(1).expect("a Fig. 5 section");
    let fig5 = fig5.split("\n## ").next().unwrap_or_default();
    assert!(fig5.contains(&format!("{BASELINE} (scripted_expert), base speed")), "{fig5}");
    assert!(!fig5.contains(VARIANTS), "{fig5}");
    assert!(md.contains(&format!("![Fig. 5. Learning curve of {SELF_LEARNING}]({SELF_LEARNING}_learning_curve.png)")));
    // Tables the store has no data for are named, not drawn empty.
    assert!(md.contains("No data in these studies for: Table II, Table III, Table IV."), "{md}");
}

#[test]
fn study_arguments_restrict_the_report() {
    let db = store();
    let out = tempfile::tempdir().unwrap();
    let (code, stdout, stderr) = report(db, &[SWEEP, BASELINE], out.path());
    assert_eq!(code, 0, "{stderr}");
    let md = std::fs::read_to_string(out.path().join("report.md")).unwrap();
    assert!(md.contains("## Fig. 6. Efficiency vs motor speed, t_sweep") && md.contains("## Table I."), "{md}");
    row(&md, &[BASELINE, "-", "grasping"]);
    for other in [VARIANTS, SELF_LEARNING, TRANSFER] {
        assert!(!md.contains(other) && !stdout.contains(other), "{other} reported:\n{md}");
    }
    let mut files: Vec<String> =
        std::fs::read_dir(out.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    files.sort();
    assert_eq!(files, ["report.md", "t_sweep_efficiency.png", "t_sweep_efficiency.svg"]);
}

#[test]
fn an_unknown_study_is_bad_input() {
    let out = tempfile::tempdir().unwrap();
    let (code, _, stderr) = report(store(), &[SWEEP, "no_such_study"], out.path());
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("no study named `no_such_study`") && stderr.contains(SELF_LEARNING), "{stderr}");
    assert!(!out.path().join("report.md").exists());
}

#[test]
fn a_missing_empty_or_foreign_db_is_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let missing = dir.path().join("missing.db");
    let (code, _, stderr) = report(&missing, &[], &out);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("missing.db") && stderr.contains("does not exist"), "{stderr}");
    assert!(!missing.exists(), "the report created the store");

    let empty_file = dir.path().join("empty.db");
    std::fs::write(&empty_file, b"").unwrap();
    let (code, _, stderr) = report(&empty_file, &[], &out);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("empty.db") && stderr.contains("is empty"), "{stderr}");

    let foreign = dir.path().join("notes.txt");
    std::fs::write(&foreign, "not a database, just text\n".repeat(100)).unwrap();
    let (code, _, stderr) = report(&foreign, &[], &out);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("notes.txt") && stderr.contains("is not an SQLite file"), "{stderr}");

    let no_studies = dir.path().join("fresh.db");
    rt().block_on(async { aquabot_store::SqliteStore::open(&no_studies).await.unwrap().close().await });
    let (code, _, stderr) = report(&no_studies, &[], &out);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("fresh.db") && stderr.contains("holds no study"), "{stderr}");
    assert!(!out.join("report.md").exists());
}
