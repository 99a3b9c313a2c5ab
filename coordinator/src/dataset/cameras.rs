//! The camera images of a dataset, rendered from the recorded states as the writer writes them.
//!
//! A frame costs about 20 control steps of physics (`vfaug bench render`), so with cameras the
//! rendering, not the simulation, sets a run's pace. It runs on as many threads as the run has
//! workers (`DatasetWriter::set_render_threads`): rendered on the coordinator's one thread, a
//! pool of any size ran at the in-process rate (2026-12-21: pool(2) 1.001 of in-process). The
//! threads take steps one at a time and the writer's thread writes each step as soon as it and
//! every step before it are rendered, in step order, so the file is the same for any thread
//! count. Compressing and hashing the file (LZ4, its checksum, SHA-256: a tenth of the work
//! in-process) stays on the writer's one thread, beside the rendering: with cameras it bounds one
//! coordinator at about 8 workers (`docs/generation-speed.md`, "2026-12-21: datasets with cameras").

use crate::Context;
use crate::dataset::chunks::McapOut;
use crate::dataset::foxglove;
use crate::dataset::schema::{camera_frame, camera_topic};
use std::collections::BTreeMap;
use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use vfaug_protocol::layout::OBS_DIM;
use vfaug_protocol::{CameraConfig, Config, Observation, TaskConfig};
use vfaug_worker::render::{self, CameraId};

/// Steps the render threads may get ahead of the writer, at most (the writer is the faster, so
/// few are held): an episode of the default task is one block.
const BLOCK_STEPS: usize = 128;
/// The images of a block held in memory, at most (or one step's, if larger): 128 steps at
/// 96 × 96 with depth are 17 MB, one step at 1024 × 1024 is 15 MB.
const BLOCK_BYTES: usize = 64 << 20;

/// The cameras a dataset records, their channels, and how many threads render them.
#[derive(Debug)]
pub(crate) struct Cameras {
    task: TaskConfig,
    cfg: CameraConfig,
    /// Per camera: its id, RGB channel, depth channel (empty when the cameras are off).
    pub(crate) channels: Vec<(CameraId, u16, Option<u16>)>,
    threads: usize,
}

/// One encoded image message: its channel and its bytes.
pub(crate) type ImageMessage = (u16, Vec<u8>);

impl Cameras {
    /// Adds the image schema and channels to `w` when `cfg.dataset.cameras` asks for them.
    pub(crate) fn add_channels<W: Write>(
        w: &mut McapOut<W>,
        cfg: &Config,
    ) -> std::io::Result<Self> {
        let mut channels = Vec::new();
        if cfg.dataset.cameras.enabled {
            let none = BTreeMap::new();
            let img = w.add_schema(
                foxglove::RAW_IMAGE,
                "ros2msg",
                foxglove::raw_image_schema().as_bytes(),
            )?;
            for id in CameraId::ALL {
                let rgb = w.add_channel(img, &camera_topic(id, "rgb"), "cdr", &none)?;
                let depth = if cfg.dataset.cameras.depth {
                    Some(w.add_channel(img, &camera_topic(id, "depth"), "cdr", &none)?)
                } else {
                    None
                };
                channels.push((id, rgb, depth));
            }
        }
        Ok(Self {
            task: cfg.task.clone(),
            cfg: cfg.dataset.cameras.clone(),
            channels,
            threads: 1,
        })
    }

    /// The configured image size and depth.
    pub(crate) fn config(&self) -> &CameraConfig {
        &self.cfg
    }

    /// Renders on `n` threads: at least one, at most the machine's cores (a pool may run up to 8
    /// workers a core; more render threads than cores would only take turns).
    pub(crate) fn set_threads(&mut self, n: usize) {
        let cores = crate::util::cpu::cores();
        self.threads = n.clamp(1, cores);
    }

    /// The episode's steps `0..len` in blocks, rendered one block at a time: as few as the
    /// memory bound allows, their lengths differing by one at most, so the last one does not leave
    /// threads idle.
    fn blocks(&self, len: usize) -> impl Iterator<Item = std::ops::Range<usize>> + use<> {
        let most = if self.channels.is_empty() {
            len.max(1)
        } else {
            let c = &self.cfg;
            // RGB (3 bytes) and depth (4) a pixel, per camera.
            let px = (c.width * c.height) as usize * self.channels.len();
            let step_bytes = px * if c.depth { 7 } else { 3 };
            (BLOCK_BYTES / step_bytes.max(1)).clamp(1, BLOCK_STEPS)
        };
        let n = len.div_ceil(most);
        (0..n).map(move |k| k * len / n..(k + 1) * len / n)
    }

    /// Renders the steps `obs` block by block and hands each step's image messages to
    /// `each(t, messages)` in step order (empty when the cameras are off); `stamp(t)` is step
    /// t's time. With more than one thread, `each` runs on the calling thread while the render
    /// threads go on: each thread takes the next step not yet taken, and a step is handed on as
    /// soon as it and every step before it are rendered. An error from `each` stops the threads
    /// and is returned.
    pub(crate) fn render_each(
        &self,
        obs: &[[f32; OBS_DIM]],
        stamp: impl Fn(usize) -> u64 + Sync,
        mut each: impl FnMut(usize, Vec<ImageMessage>) -> crate::Result<()>,
    ) -> crate::Result<()> {
        for b in self.blocks(obs.len()) {
            self.render_block(&obs[b.clone()], b.start, &stamp, &mut each)?;
        }
        Ok(())
    }

    /// [`Self::render_each`] for the steps `first..first + block.len()`.
    fn render_block(
        &self,
        block: &[[f32; OBS_DIM]],
        first: usize,
        stamp: &(impl Fn(usize) -> u64 + Sync),
        each: &mut impl FnMut(usize, Vec<ImageMessage>) -> crate::Result<()>,
    ) -> crate::Result<()> {
        if self.channels.is_empty() {
            return (0..block.len()).try_for_each(|i| each(first + i, Vec::new()));
        }
        let one = |i: usize| self.step(&Observation::from_array(&block[i]), stamp(first + i));
        let threads = self.threads.min(block.len());
        if threads <= 1 {
            return (0..block.len()).try_for_each(|i| each(first + i, one(i)));
        }
        // Steps are taken, not shared out in fixed runs: the threads run beside the writer and
        // the workers, so the scheduler slows them unevenly, and with fixed runs a block waited
        // for the slowest thread while a core idled. Writing as steps come in keeps the writer's
        // compression beside the rendering instead of after it.
        let (next, stop) = (AtomicUsize::new(0), AtomicBool::new(false));
        let (tx, rx) = std::sync::mpsc::channel::<(usize, Vec<ImageMessage>)>();
        std::thread::scope(|s| {
            for _ in 0..threads {
                let tx = tx.clone();
                let (next, stop, one) = (&next, &stop, &one);
                let spawned = std::thread::Builder::new()
                    .name("vfaug-render".into())
                    .spawn_scoped(s, move || {
                        while !stop.load(Ordering::Relaxed) {
                            let i = next.fetch_add(1, Ordering::Relaxed);
                            if i >= block.len() || tx.send((i, one(i))).is_err() {
                                return;
                            }
                        }
                    });
                if let Err(e) = spawned {
                    stop.store(true, Ordering::Relaxed);
                    return Err(e).context("starting a thread to render the camera images");
                }
            }
            drop(tx);
            let mut pending = std::collections::BTreeMap::new();
            let mut due = 0;
            let r = (|| {
                for (i, msgs) in rx.iter() {
                    pending.insert(i, msgs);
                    while let Some(msgs) = pending.remove(&due) {
                        each(first + due, msgs)?;
                        due += 1;
                    }
                }
                // Every sender is gone: all rendered unless a thread panicked (the scope
                // re-raises that when it joins).
                Ok(())
            })();
            if r.is_err() {
                stop.store(true, Ordering::Relaxed);
            }
            r
        })
    }

    /// Both cameras' messages of one state at time `ts`.
    fn step(&self, o: &Observation, ts: u64) -> Vec<ImageMessage> {
        let c = &self.cfg;
        let mut out = Vec::with_capacity(2 * self.channels.len());
        for &(id, rgb_ch, depth_ch) in &self.channels {
            let f = render::render_camera(&self.task, o, id, c.width, c.height, c.depth);
            let frame_id = camera_frame(id);
            out.push((rgb_ch, foxglove::raw_rgb(ts, &frame_id, &f)));
            if let Some(d) = depth_ch {
                out.push((d, foxglove::raw_depth(ts, &frame_id, &f)));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cameras(threads: usize) -> Cameras {
        let mut cfg = Config::default();
        cfg.dataset.cameras.enabled = true;
        (cfg.dataset.cameras.width, cfg.dataset.cameras.height) = (16, 12);
        let mut w = McapOut::new(Vec::new(), "", "", 0).expect("writer");
        let mut c = Cameras::add_channels(&mut w, &cfg).expect("channels");
        c.set_threads(threads);
        c
    }

    /// Observations that differ from step to step, so misordered images would show.
    fn steps(n: usize) -> Vec<[f32; OBS_DIM]> {
        (0..n)
            .map(|t| {
                let mut o = Observation {
                    ee_pos: [0.0, 0.0, 0.3 - 0.01 * t as f32],
                    ee_yaw_cos_sin: [1.0, 0.0],
                    gripper_opening: 0.09,
                    cube_pos: [0.002 * t as f32, 0.0, 0.025],
                    cube_quat: [0.0, 0.0, 0.0, 1.0],
                    ..Default::default()
                };
                o.cube_rel_ee = [o.cube_pos[0], 0.0, o.cube_pos[2] - o.ee_pos[2]];
                o.to_array()
            })
            .collect()
    }

    #[test]
    fn render_threads_hand_on_the_steps_in_order_with_the_one_threads_images() {
        // Three blocks: the steps of the later ones are handed on with their episode index.
        let obs = steps(300);
        let collect = |c: &Cameras| {
            let mut got = Vec::new();
            c.render_each(
                &obs,
                |t| t as u64,
                |t, m| {
                    got.push((t, m));
                    Ok(())
                },
            )
            .expect("render");
            got
        };
        let one = collect(&cameras(1));
        assert_eq!(one.len(), 300);
        assert!(
            one.iter()
                .enumerate()
                .all(|(i, (t, m))| *t == i && m.len() == 4)
        );
        assert_eq!(collect(&cameras(3)), one);
    }

    #[test]
    fn blocks_cover_an_episode_once_within_the_memory_bound_in_near_equal_lengths() {
        let small = cameras(300);
        let mut big = cameras(300);
        (big.cfg.width, big.cfg.height) = (1024, 1024);
        for (c, most) in [(&small, BLOCK_STEPS), (&big, 4)] {
            for len in [0, 1, 3, 10, 127, 128, 129, 300, 1000] {
                let b: Vec<_> = c.blocks(len).collect();
                assert_eq!(
                    b.iter().map(|r| r.len()).sum::<usize>(),
                    len,
                    "{len}: {b:?}"
                );
                assert!(b.windows(2).all(|w| w[0].end == w[1].start), "{b:?}");
                assert!(b.iter().all(|r| r.len() <= most && !r.is_empty()), "{b:?}");
                let (lo, hi) = b.iter().fold((usize::MAX, 0), |(lo, hi), r| {
                    (lo.min(r.len()), hi.max(r.len()))
                });
                assert!(b.is_empty() || hi - lo <= 1, "{len}: {b:?}");
            }
        }
        // More threads than cores asked for (a pool of 8 workers a core) take turns no more.
        let cores = crate::util::cpu::cores();
        assert_eq!(small.threads, 300.min(cores));
    }

    #[test]
    fn an_error_while_writing_stops_the_render_threads_and_is_returned() {
        let obs = steps(40);
        let mut calls = Vec::new();
        let r = cameras(3).render_each(
            &obs,
            |t| t as u64,
            |t, _| {
                calls.push(t);
                if t == 5 {
                    crate::bail!("disk full at step {t}");
                }
                Ok(())
            },
        );
        let e = r.expect_err("the writer's error");
        assert!(e.to_string().contains("disk full at step 5"), "{e}");
        assert_eq!(calls, (0..=5).collect::<Vec<_>>());
    }
}
