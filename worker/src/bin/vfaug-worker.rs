//! The worker process. The pool protocol over iceoryx2 lands with the worker-pool issue; until
//! then the binary only reports its version so the coordinator can check it is installed.

fn main() {
    println!(
        "vfaug-worker {} (layout v{})",
        env!("CARGO_PKG_VERSION"),
        vfaug_protocol::LAYOUT_VERSION
    );
}
