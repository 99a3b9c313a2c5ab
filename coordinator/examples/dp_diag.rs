use vfaug_policy::Policy;
fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    let eps = vfaug_coordinator::mcap_io::load_episodes(std::path::Path::new(&a[1]))?;
    let Policy::Dp(p) = Policy::load(std::path::Path::new(&a[2]), 1)? else {
        anyhow::bail!("not dp")
    };
    let e = &eps[0];
    for t in [0usize, 10, 20, 30, 40, 50, 60, 70, 80] {
        if t + 1 >= e.obs.len() {
            break;
        }
        let prev = if t == 0 { 0 } else { t - 1 };
        let mut h = e.obs[prev].to_vec();
        h.extend_from_slice(&e.obs[t]);
        let chunk = p.plan(&h, t as u64);
        let mut s = format!("t={t:<3}");
        for j in [0usize, 4, 7] {
            if t + j >= e.actions.len() {
                break;
            }
            let d = &e.actions[t + j];
            let q = &chunk[j * 5..j * 5 + 5];
            s += &format!(
                " | j{j} demo [{:+.4} {:+.4} {:+.4} {:+.3} {:+.2}] dp [{:+.4} {:+.4} {:+.4} {:+.3} {:+.2}]",
                d[0], d[1], d[2], d[3], d[4], q[0], q[1], q[2], q[3], q[4]
            );
        }
        println!("{s}");
    }
    Ok(())
}
