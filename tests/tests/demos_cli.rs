//! `vfaug demos` end to end: the JSON summary, byte-identical files for the same seed, and no
//! clobbering of an existing file.

use vfaug_tests::{TempDir, last_json, stderr, vfaug};

fn demos(out: &str, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "demos", "--count", "12", "--seed", "4", "--out", out, "--json", "-q",
    ];
    args.extend_from_slice(extra);
    vfaug(&args)
}

#[test]
fn same_seed_gives_a_byte_identical_demo_file() {
    let dir = TempDir::new("demos");
    for mode in [&[][..], &["--random-start"][..]] {
        let (a, b) = (dir.join("a.bin"), dir.join("b.bin"));
        let ja = demos(a.to_str().expect("utf-8"), &[mode, &["--force"]].concat());
        assert!(ja.status.success(), "{}", stderr(&ja));
        let jb = demos(b.to_str().expect("utf-8"), &[mode, &["--force"]].concat());
        let (ja, jb) = (last_json(&ja), last_json(&jb));
        assert_eq!(ja["planned"], 12);
        assert!(ja["success_rate"].as_f64().expect("rate") >= 0.98, "{ja}");
        assert!(ja["plan_ms_median"].as_f64().expect("ms") > 0.0);
        assert!(
            ja["plan_ms_p95"].as_f64().expect("ms") >= ja["plan_ms_median"].as_f64().expect("ms")
        );
        assert_eq!(ja["sha256"], jb["sha256"]);
        assert_eq!(
            std::fs::read(&a).expect("a"),
            std::fs::read(&b).expect("b"),
            "mode {mode:?}"
        );
    }
}

#[test]
fn existing_output_is_not_clobbered_without_force() {
    let dir = TempDir::new("demos-clobber");
    let f = dir.join("keep.bin");
    std::fs::write(&f, b"precious").expect("write");
    let out = demos(f.to_str().expect("utf-8"), &[]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--force"), "{}", stderr(&out));
    assert_eq!(std::fs::read(&f).expect("read"), b"precious");
}
