//! The simulator's command-line tools. The simulator itself is tested in crates/sim/tests.

mod common;

use common::*;

#[test]
fn snapshot_writes_the_same_pngs_for_the_same_seed() {
    let dir = tempfile::tempdir().unwrap();
    let task = repo().join("tasks/grasping.yaml");
    for (sub, seed) in [("a", "11"), ("b", "11"), ("c", "12")] {
        let out = aquabot()
            .args(["sim", "snapshot"])
            .arg(&task)
            .args(["--seed", seed, "--out"])
            .arg(dir.path().join(sub))
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
    for cam in ["top", "front", "pool_left", "pool_right"] {
        let a = std::fs::read(dir.path().join("a").join(format!("{cam}.png"))).unwrap();
        let b = std::fs::read(dir.path().join("b").join(format!("{cam}.png"))).unwrap();
        let c = std::fs::read(dir.path().join("c").join(format!("{cam}.png"))).unwrap();
        assert_eq!(a, b, "{cam}: same seed, different bytes");
        assert_ne!(a, c, "{cam}: a different seed gave the same image");
    }
    let (w, h, rgb) = aquabot_perception::decode_png(&dir.path().join("a/pool_left.png")).unwrap();
    assert_eq!((w, h, rgb.len()), (640, 480, 640 * 480 * 3));
}
