//! The stress suite: `vfaug stress` runs the pool with 8 workers on this machine's cores under
//! a random schedule of worker SIGKILL / SIGSTOP / SIGCONT, a slow consumer, and SIGKILL +
//! restart of a `vfaug serve` coordinator, and checks every output against the fault-free
//! in-process reference, that nothing leaks and that the coordinator's memory stays bounded.

use std::process::Command;
use vfaug_tests::{bin, last_json, stderr};

#[test]
fn stress_suite_survives_100_worker_faults_with_output_identical_to_the_fault_free_run() {
    let o = Command::new(bin("vfaug"))
        .args([
            "stress",
            "--duration",
            "20s",
            "--workers",
            "8",
            "--json",
            "-q",
        ])
        .output()
        .expect("run vfaug stress");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "stress failed:\n{out}\n{}", stderr(&o));
    let j = last_json(&o);
    eprintln!("{out}");
    assert_eq!(j["verified"], true, "{j}");
    assert_eq!(j["outputs_matched"], true, "{j}");
    assert_eq!(j["no_leaks"], true, "{j}");
    assert_eq!(j["memory_bounded"], true, "{j}");
    assert!(
        j["faults_injected"].as_u64().expect("n") >= 100,
        "at least 100 worker faults: {j}"
    );
    for k in ["sigkill", "sigstop_sigcont", "sigstop_hang"] {
        assert!(j[k].as_u64().expect("n") >= 1, "{k}: {j}");
    }
    assert!(j["redispatched"].as_u64().expect("n") >= 1, "{j}");
    assert!(j["coordinator_restarts"].as_u64().expect("n") >= 1, "{j}");
}

#[test]
fn stress_refuses_a_bad_duration() {
    let o = Command::new(bin("vfaug"))
        .args(["stress", "--duration", "soon"])
        .output()
        .expect("run vfaug stress");
    assert!(!o.status.success());
    assert!(stderr(&o).contains("duration"), "{}", stderr(&o));
}
