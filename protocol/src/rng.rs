//! Deterministic random streams keyed by (run seed, item id).
//!
//! Every random draw in vfaug comes from a stream derived here, never from time or arrival order,
//! so a dataset does not depend on which worker ran what. The generator is our own
//! (SplitMix64 seeding a xoshiro256**): a few lines whose output is fixed forever, where a crate's
//! stream could change with its version and silently change every golden hash.

/// A xoshiro256** generator.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
}

fn splitmix64(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Domains keep streams for different purposes apart even for equal ids.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Domain {
    /// Scripted simulation episodes.
    Sim = 1,
    /// Planned demonstrations.
    Demo = 2,
    /// Velocity-field rollouts.
    Rollout = 3,
    /// Policy evaluation episodes.
    Eval = 4,
}

impl Rng {
    /// The stream of item `ids` (e.g. `[demo_id, k]`) in `domain` of the run `seed`.
    pub fn for_item(seed: u64, domain: Domain, ids: &[u64]) -> Self {
        let mut x = seed ^ (domain as u64).wrapping_mul(0xD1B5_4A32_D192_ED03);
        let mut mix = splitmix64(&mut x);
        for &id in ids {
            x ^= id.wrapping_add(mix);
            mix = splitmix64(&mut x);
        }
        let mut s = [0u64; 4];
        for v in &mut s {
            *v = splitmix64(&mut x);
        }
        Self { s }
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit() as f32
    }

    /// Uniform in [c − h, c + h).
    pub fn around(&mut self, c: f32, h: f32) -> f32 {
        self.uniform(c - h, c + h)
    }

    /// An integer uniform in [0, max] (one draw; `max` itself only when the floor lands there).
    pub fn up_to(&mut self, max: u32) -> u32 {
        ((self.unit() * (max as f64 + 1.0)) as u32).min(max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn up_to_covers_zero_to_max_and_nothing_else() {
        let mut r = Rng::for_item(5, Domain::Rollout, &[1]);
        let mut seen = [0u32; 4];
        for _ in 0..4000 {
            seen[r.up_to(3) as usize] += 1;
        }
        assert!(seen.iter().all(|&n| (850..1150).contains(&n)), "{seen:?}");
        assert_eq!(r.up_to(0), 0);
    }

    #[test]
    fn streams_are_fixed_and_distinct() {
        let a: Vec<u64> = {
            let mut r = Rng::for_item(7, Domain::Sim, &[3]);
            (0..4).map(|_| r.next_u64()).collect()
        };
        let mut r = Rng::for_item(7, Domain::Sim, &[3]);
        assert_eq!(a, (0..4).map(|_| r.next_u64()).collect::<Vec<_>>());
        let mut other = Rng::for_item(7, Domain::Sim, &[4]);
        assert_ne!(a[0], other.next_u64());
        let mut dom = Rng::for_item(7, Domain::Demo, &[3]);
        assert_ne!(a[0], dom.next_u64());
        let mut pair = Rng::for_item(7, Domain::Rollout, &[1, 2]);
        let mut swapped = Rng::for_item(7, Domain::Rollout, &[2, 1]);
        assert_ne!(pair.next_u64(), swapped.next_u64());
    }

    #[test]
    fn unit_is_in_range() {
        let mut r = Rng::for_item(1, Domain::Eval, &[]);
        for _ in 0..10_000 {
            let u = r.unit();
            assert!((0.0..1.0).contains(&u));
        }
    }
}
