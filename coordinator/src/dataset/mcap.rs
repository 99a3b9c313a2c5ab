//! The MCAP dataset: a streaming writer (episodes in canonical order, written as they are
//! merged, so memory does not grow with the dataset) and a reader that decodes it back.
//!
//! Layout (see docs/dataset.md): ros2msg schemas with CDR (little-endian) messages, so Python's
//! `mcap` + `mcap-ros2-support` and Foxglove decode them without a converter.
//!
//! * `/vfaug/episode` (`vfaug_msgs/msg/Episode`): one message per episode, at its first step —
//!   index, source (demo/field/rnd), demo id, k, seed, success, length, initial state.
//! * `/vfaug/step` (`vfaug_msgs/msg/Step`): one message per control step — episode index, step,
//!   the named observation fields and the action fields.
//! * Metadata record `vfaug`: format and layout versions, seed, configuration (TOML) and its
//!   SHA-256, field names, counts by source.
//!
//! Time base: simulated time. Episodes follow each other on one clock, 50 ms a control step with
//! a 1 s gap between episodes, so Foxglove plays them one after another.

pub use crate::dataset::reader::{
    Dataset, ImageStream, load_episodes, read_dataset, read_dataset_with,
};
pub use crate::dataset::schema::*;
pub use crate::dataset::writer::{DatasetCounts, DatasetWriter, Provenance};

#[cfg(test)]
mod tests {
    use super::*;
    use vfaug_protocol::episodes::{Episode, EpisodeId, Source};
    use vfaug_protocol::layout::{ACTION_DIM, OBS_DIM};
    use vfaug_protocol::{Action, Config, Observation};

    fn ep(source: Source, demo_id: u64, k: u32, n: usize) -> Episode {
        Episode {
            id: EpisodeId { source, demo_id, k },
            success: true,
            init: [0.5; 8],
            obs: (0..n).map(|t| [t as f32 * 0.25; OBS_DIM]).collect(),
            actions: (0..n).map(|t| [-(t as f32); ACTION_DIM]).collect(),
        }
    }

    #[test]
    fn write_then_read_back() {
        let dir = std::env::temp_dir().join(format!("vfaug-mcap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("d.mcap");
        let prov = Provenance {
            seed: 4,
            config_toml: "[run]\nseed = 4\n".into(),
        };
        let mut w = DatasetWriter::create(&path, prov.clone(), &Config::default()).expect("create");
        let eps = vec![ep(Source::Demo, 0, 0, 3), ep(Source::Field, 0, 1, 5)];
        for e in &eps {
            w.write(e).expect("write");
        }
        assert!(!path.exists(), "nothing under the final name before finish");
        let c = w.finish().expect("finish");
        assert_eq!(c.transitions, 8);
        let d = read_dataset(&path).expect("read");
        assert_eq!(d.episodes, eps);
        assert_eq!(d.provenance, prov);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The SHA-256 taken while writing (chunks as they pass, then the re-ordered summary read
    /// back) is the finished file's, over many chunks.
    #[test]
    fn hash_taken_while_writing_is_the_files_hash() {
        let dir = std::env::temp_dir().join(format!("vfaug-mcap-sha-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("d.mcap");
        let prov = Provenance {
            seed: 9,
            config_toml: "[run]\nseed = 9\n".into(),
        };
        let mut w = DatasetWriter::create(&path, prov, &Config::default()).expect("create");
        // Steps of distinct values, so LZ4 leaves the chunks large: several MiB in all.
        for i in 0..40u32 {
            let mut e = ep(Source::Field, u64::from(i), i, 400);
            for (t, o) in e.obs.iter_mut().enumerate() {
                for (j, v) in o.iter_mut().enumerate() {
                    *v = ((i as usize * 7919 + t * 31 + j) as f32).sin();
                }
            }
            w.write(&e).expect("write");
        }
        let c = w.finish().expect("finish");
        let len = std::fs::metadata(&path).expect("meta").len();
        assert!(len > 2 << 20, "{len} bytes: want several chunks");
        assert_eq!(
            c.sha256,
            crate::util::hash::sha256_file(&path).expect("hash")
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A writer on its own thread writes the bytes the inline one writes: the same calls in
    /// the same order, over many chunks, with batches sent mid-episode as well as at its end,
    /// and chunks compressed on threads or on the writer's.
    #[test]
    fn piped_writer_writes_the_inline_writers_bytes() {
        let dir = std::env::temp_dir().join(format!("vfaug-mcap-pipe-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let prov = Provenance {
            seed: 3,
            config_toml: "[run]\nseed = 3\n".into(),
        };
        let mut cfg = Config::default();
        cfg.dataset.scene = true;
        let eps: Vec<Episode> = (0..30u32)
            .map(|i| {
                let mut e = ep(Source::Field, u64::from(i), i, 300);
                for (t, o) in e.obs.iter_mut().enumerate() {
                    for (j, v) in o.iter_mut().enumerate() {
                        *v = ((i as usize * 7919 + t * 31 + j) as f32).sin();
                    }
                }
                e
            })
            .collect();
        let mut shas = Vec::new();
        let (mut bytes, mut counts) = (Vec::new(), Vec::new());
        // (name, batch bytes and compression threads when piped)
        let ways = [
            ("inline", None),
            ("piped", Some((1 << 20, 2))),
            ("small", Some((999, 0))),
        ];
        for (name, batch) in ways {
            let path = dir.join(format!("{name}.mcap"));
            let mut w = DatasetWriter::create(&path, prov.clone(), &cfg).expect("create");
            if let Some((b, threads)) = batch {
                w.pipe(b, threads).expect("pipe");
            }
            w.write_all(&eps).expect("write");
            let c = w.finish().expect("finish");
            assert_eq!(c.writer_thread_cpu_s.is_some(), batch.is_some(), "{name}");
            assert_eq!(
                c.sha256,
                crate::util::hash::sha256_file(&path).expect("hash")
            );
            assert_eq!(read_dataset(&path).expect("read").episodes, eps, "{name}");
            shas.push(c.sha256.clone());
            bytes.push(std::fs::metadata(&path).expect("meta").len());
            counts.push(c);
        }
        // The same file, so equal counts, whatever the writer thread's CPU time was.
        assert!(counts.iter().all(|c| *c == counts[0]), "{counts:?}");
        assert!(
            bytes[0] > 2 << 20,
            "{} bytes: want several chunks",
            bytes[0]
        );
        assert!(shas.iter().all(|s| *s == shas[0]), "{shas:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn schema_names_every_field() {
        let s = step_schema();
        for (name, _, _) in Observation::FIELDS.iter().chain(Action::FIELDS.iter()) {
            assert!(s.contains(name), "{name}");
        }
    }
}
