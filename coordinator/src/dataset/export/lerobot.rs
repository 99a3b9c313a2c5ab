//! A LeRobot v3.0 dataset (`codebase_version` "v3.0"), the layout of `lerobot.datasets` 0.4:
//!
//! ```text
//! meta/info.json                                 features, fps, totals, path templates
//! meta/stats.json                                min, max, mean, std, count per feature
//! meta/tasks.parquet                             task_index, with the task text as the index
//! meta/episodes/chunk-000/file-000.parquet       one row per episode: length, tasks, frame
//!                                                range, data file, per-episode stats, and
//!                                                vfaug's source / demo_id / k
//! data/chunk-000/file-000.parquet                one row per frame: observation.state [17],
//!                                                action [5] (fixed-size float32 lists),
//!                                                timestamp, frame_index, episode_index, index,
//!                                                task_index
//! ```
//!
//! Data files roll over at LeRobot's 100 MB default, at episode boundaries (an episode lives in
//! one file); 1000 files a chunk directory. Parquet with Snappy, as LeRobot writes it.

use super::table::{OutDir, action_names, camera_streams, control_dt_ns, observation_names};
use crate::Context;
use crate::dataset::stream::{DatasetStream, EpisodeImages, StreamSummary};
use arrow_array::builder::{ListBuilder, StringBuilder};
use arrow_array::{
    ArrayRef, BinaryArray, FixedSizeListArray, Float32Array, Int64Array, ListArray, RecordBatch,
    StringArray, StructArray,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde_json::json;
use std::collections::BTreeMap;
use std::sync::Arc;
use vfaug_protocol::layout::{ACTION_DIM, OBS_DIM};

/// LeRobot's dataset format version written here.
pub const CODEBASE_VERSION: &str = "v3.0";
/// The one task of every episode.
pub const TASK: &str = "Lift the cube off the table";
const CHUNKS_SIZE: usize = 1000;
const DATA_FILE_MB: u64 = 100;

fn chunk_file(file_no: usize) -> (i64, i64) {
    (
        (file_no / CHUNKS_SIZE) as i64,
        (file_no % CHUNKS_SIZE) as i64,
    )
}

fn chunk_path(dir: &str, file_no: usize) -> String {
    let (c, f) = chunk_file(file_no);
    format!("{dir}/chunk-{c:03}/file-{f:03}.parquet")
}

mod stats;
pub use stats::Stats;
use stats::{EpisodeFrames, FeatureStats, SCALARS, StatsAcc};

fn float_list(values: &[f32], dim: usize) -> crate::Result<ArrayRef> {
    let item = Arc::new(Field::new("item", DataType::Float32, true));
    Ok(Arc::new(FixedSizeListArray::try_new(
        item,
        dim as i32,
        Arc::new(Float32Array::from(values.to_vec())),
        None,
    )?))
}

/// Arrow type of a Hugging Face `datasets.Image` column: PNG bytes and an (unused) path.
fn image_type() -> DataType {
    DataType::Struct(
        vec![
            Field::new("bytes", DataType::Binary, true),
            Field::new("path", DataType::Utf8, true),
        ]
        .into(),
    )
}

/// PNG encoding of one RGB frame.
pub fn png_rgb(w: u32, h: u32, rgb: &[u8]) -> crate::Result<Vec<u8>> {
    let mut buf = Vec::new();
    {
        let mut e = png::Encoder::new(&mut buf, w, h);
        e.set_color(png::ColorType::Rgb);
        e.set_depth(png::BitDepth::Eight);
        let mut wr = e.write_header()?;
        wr.write_image_data(rgb)?;
        wr.finish()?;
    }
    Ok(buf)
}

/// The dataset's RGB cameras, in the export's key order (scene first): their camera topics,
/// feature keys and shapes.
#[derive(Debug, Clone, Default)]
struct Cameras {
    topics: Vec<String>,
    keys: Vec<String>,
    shapes: Vec<(u32, u32)>,
}

impl Cameras {
    fn of(images: &EpisodeImages) -> crate::Result<Self> {
        let mut s = Self::default();
        for c in camera_streams(images)?.into_iter().filter(|c| !c.depth) {
            s.topics.push(c.topic.to_string());
            s.keys.push(format!("observation.images.{}", c.camera));
            s.shapes.push((c.images.height, c.images.width));
        }
        Ok(s)
    }

    /// Every RGB frame of an episode as PNG, per camera.
    fn pngs(&self, images: &EpisodeImages) -> crate::Result<Vec<Vec<Vec<u8>>>> {
        self.topics
            .iter()
            .map(|t| {
                let img = images
                    .get(t)
                    .with_context(|| format!("no images on {t} in an episode"))?;
                let frame = (img.width * img.height * 3) as usize;
                img.data
                    .chunks_exact(frame)
                    .map(|f| png_rgb(img.width, img.height, f))
                    .collect()
            })
            .collect()
    }
}

fn frame_schema(images: &Cameras) -> Arc<Schema> {
    let list = |n: usize| {
        DataType::FixedSizeList(
            Arc::new(Field::new("item", DataType::Float32, true)),
            n as i32,
        )
    };
    let mut fields = vec![
        Field::new("observation.state", list(OBS_DIM), false),
        Field::new("action", list(ACTION_DIM), false),
        Field::new("timestamp", DataType::Float32, false),
        Field::new("frame_index", DataType::Int64, false),
        Field::new("episode_index", DataType::Int64, false),
        Field::new("index", DataType::Int64, false),
        Field::new("task_index", DataType::Int64, false),
    ];
    for k in &images.keys {
        fields.push(Field::new(k, image_type(), false));
    }
    Arc::new(Schema::new(fields))
}

fn props() -> WriterProperties {
    WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_created_by(format!("vfaug {}", env!("CARGO_PKG_VERSION")))
        .build()
}

/// A parquet file's row group is closed once it holds this much, so the writer's buffer stays
/// small whatever the file's size.
const ROW_GROUP_BYTES: usize = 1 << 20;

fn create_parquet(
    out: &OutDir,
    rel: &str,
    schema: Arc<Schema>,
) -> crate::Result<ArrowWriter<std::fs::File>> {
    let path = out.file(rel)?;
    let file = std::fs::File::create(&path).with_context(|| format!("creating {rel}"))?;
    ArrowWriter::try_new(file, schema, Some(props())).with_context(|| format!("writing {rel}"))
}

fn append(w: &mut ArrowWriter<std::fs::File>, rel: &str, b: &RecordBatch) -> crate::Result<()> {
    w.write(b).with_context(|| format!("writing {rel}"))?;
    if w.in_progress_size() > ROW_GROUP_BYTES {
        w.flush().with_context(|| format!("writing {rel}"))?;
    }
    Ok(())
}

fn write_parquet(out: &OutDir, rel: &str, batch: &RecordBatch) -> crate::Result<()> {
    let mut w = create_parquet(out, rel, batch.schema())?;
    append(&mut w, rel, batch)?;
    w.close().with_context(|| format!("closing {rel}"))?;
    Ok(())
}

/// The frames of one episode as a record batch.
fn frames_batch(e: &EpisodeFrames, cams: &Cameras, dt: f64) -> crate::Result<RecordBatch> {
    let n = e.len();
    let mut ts = Vec::with_capacity(n);
    let mut cols: [Vec<i64>; 4] = Default::default();
    for f in 0..n {
        let row = e.scalars(f, dt);
        ts.push(row[0] as f32);
        for j in 0..4 {
            cols[j].push(row[j + 1] as i64);
        }
    }
    let [fi, ei, ii, ti] = cols;
    let state: Vec<f32> = e.ep.obs.iter().flatten().copied().collect();
    let action: Vec<f32> = e.ep.actions.iter().flatten().copied().collect();
    let mut arrays: Vec<ArrayRef> = vec![
        float_list(&state, OBS_DIM)?,
        float_list(&action, ACTION_DIM)?,
        Arc::new(Float32Array::from(ts)),
        Arc::new(Int64Array::from(fi)),
        Arc::new(Int64Array::from(ei)),
        Arc::new(Int64Array::from(ii)),
        Arc::new(Int64Array::from(ti)),
    ];
    for pngs in &e.pngs {
        let bytes = BinaryArray::from_iter_values(pngs.iter());
        let paths = StringArray::from(vec![None::<&str>; n]);
        let DataType::Struct(fields) = image_type() else {
            unreachable!("image_type is a struct")
        };
        arrays.push(Arc::new(StructArray::try_new(
            fields,
            vec![Arc::new(bytes), Arc::new(paths)],
            None,
        )?));
    }
    Ok(RecordBatch::try_new(frame_schema(cams), arrays)?)
}

/// Estimated parquet bytes of a frame, for the file rollover.
fn frame_bytes() -> u64 {
    4 * (OBS_DIM + ACTION_DIM) as u64 + 4 + 8 * 4
}

fn f64_list(rows: &[Vec<f64>]) -> ArrayRef {
    let mut b = ListBuilder::new(arrow_array::builder::Float64Builder::new());
    for r in rows {
        b.values().append_slice(r);
        b.append(true);
    }
    Arc::new(b.finish())
}

fn i64_list(rows: &[i64]) -> ArrayRef {
    let mut b = ListBuilder::new(arrow_array::builder::Int64Builder::new());
    for r in rows {
        b.values().append_value(*r);
        b.append(true);
    }
    Arc::new(b.finish())
}

fn tasks_list(n: usize) -> ListArray {
    let mut b = ListBuilder::new(StringBuilder::new());
    for _ in 0..n {
        b.values().append_value(TASK);
        b.append(true);
    }
    b.finish()
}

/// What `meta/info.json` says of the whole dataset.
struct Totals<'a> {
    episodes: usize,
    frames: usize,
    fps: u32,
    files: usize,
    metadata: &'a BTreeMap<String, String>,
}

fn info(t: &Totals, images: &Cameras) -> serde_json::Value {
    let scalar = |dtype: &str| json!({"dtype": dtype, "shape": [1], "names": null});
    let mut features = serde_json::Map::new();
    features.insert(
        "observation.state".into(),
        json!({"dtype": "float32", "shape": [OBS_DIM], "names": observation_names()}),
    );
    features.insert(
        "action".into(),
        json!({"dtype": "float32", "shape": [ACTION_DIM], "names": action_names()}),
    );
    for (name, dtype) in SCALARS {
        features.insert(name.into(), scalar(dtype));
    }
    for (k, (h, w)) in images.keys.iter().zip(&images.shapes) {
        features.insert(
            k.clone(),
            json!({"dtype": "image", "shape": [h, w, 3], "names": ["height", "width", "channels"]}),
        );
    }
    let m = &t.metadata;
    json!({
        "codebase_version": CODEBASE_VERSION,
        "robot_type": "vfaug_parallel_jaw_gripper",
        "total_episodes": t.episodes,
        "total_frames": t.frames,
        "total_tasks": 1,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": DATA_FILE_MB,
        "video_files_size_in_mb": 500,
        "fps": t.fps,
        "splits": {"train": format!("0:{}", t.episodes)},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": null,
        "features": features,
        "vfaug": {
            "dataset_version": m.get("dataset_version"),
            "layout_version": m.get("layout_version"),
            "seed": m.get("seed"),
            "config_sha256": m.get("config_sha256"),
            "data_files": t.files,
        },
    })
}

/// `meta/tasks.parquet`: pandas reads it back with the task text as the index, as LeRobot
/// expects (`pandas` schema metadata naming `task` the index column).
fn tasks_batch() -> crate::Result<RecordBatch> {
    let pandas = json!({
        "index_columns": ["task"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode",
                            "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": null}],
        "creator": {"library": "vfaug", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.3",
    });
    let schema = Schema::new(vec![
        Field::new("task_index", DataType::Int64, false),
        Field::new("task", DataType::Utf8, false),
    ])
    .with_metadata(std::collections::HashMap::from([(
        "pandas".to_string(),
        pandas.to_string(),
    )]));
    Ok(RecordBatch::try_new(
        Arc::new(schema),
        vec![
            Arc::new(Int64Array::from(vec![0i64])),
            Arc::new(StringArray::from(vec![TASK])),
        ],
    )?)
}

/// One row of `meta/episodes`.
struct EpisodeRow {
    len: usize,
    from: usize,
    file: usize,
    source: &'static str,
    demo_id: u64,
    k: u32,
    stats: BTreeMap<String, Stats>,
}

/// Episode rows buffered before they go to `meta/episodes` as one batch.
const EPISODE_BATCH: usize = 128;

/// `meta/episodes` rows `first..first + rows.len()`, with the per-episode statistics flattened
/// as LeRobot does (`stats/<feature>/<statistic>`).
fn episodes_batch(first: usize, rows: &[EpisodeRow]) -> crate::Result<RecordBatch> {
    let n = rows.len();
    let i64col = |f: &dyn Fn(&EpisodeRow) -> i64| -> ArrayRef {
        Arc::new(Int64Array::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let mut fields = vec![
        Field::new("episode_index", DataType::Int64, false),
        Field::new(
            "tasks",
            DataType::List(Arc::new(Field::new("item", DataType::Utf8, true))),
            false,
        ),
        Field::new("length", DataType::Int64, false),
        Field::new("dataset_from_index", DataType::Int64, false),
        Field::new("dataset_to_index", DataType::Int64, false),
        Field::new("data/chunk_index", DataType::Int64, false),
        Field::new("data/file_index", DataType::Int64, false),
        Field::new("meta/episodes/chunk_index", DataType::Int64, false),
        Field::new("meta/episodes/file_index", DataType::Int64, false),
        Field::new("source", DataType::Utf8, false),
        Field::new("demo_id", DataType::Int64, false),
        Field::new("k", DataType::Int64, false),
    ];
    let mut cols: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from(
            (first..first + n).map(|e| e as i64).collect::<Vec<_>>(),
        )),
        Arc::new(tasks_list(n)),
        i64col(&|r| r.len as i64),
        i64col(&|r| r.from as i64),
        i64col(&|r| (r.from + r.len) as i64),
        i64col(&|r| chunk_file(r.file).0),
        i64col(&|r| chunk_file(r.file).1),
        i64col(&|_| 0),
        i64col(&|_| 0),
        Arc::new(StringArray::from(
            rows.iter().map(|r| r.source).collect::<Vec<_>>(),
        )),
        i64col(&|r| r.demo_id as i64),
        i64col(&|r| r.k as i64),
    ];
    let list_f64 = DataType::List(Arc::new(Field::new("item", DataType::Float64, true)));
    let list_i64 = DataType::List(Arc::new(Field::new("item", DataType::Int64, true)));
    if let Some(first) = rows.first() {
        for feat in first.stats.keys() {
            for stat in ["min", "max", "mean", "std"] {
                fields.push(Field::new(
                    format!("stats/{feat}/{stat}"),
                    list_f64.clone(),
                    false,
                ));
                let v: Vec<Vec<f64>> = rows
                    .iter()
                    .map(|r| {
                        let s = &r.stats[feat];
                        match stat {
                            "min" => s.min.clone(),
                            "max" => s.max.clone(),
                            "mean" => s.mean.clone(),
                            _ => s.std.clone(),
                        }
                    })
                    .collect();
                cols.push(f64_list(&v));
            }
            fields.push(Field::new(
                format!("stats/{feat}/count"),
                list_i64.clone(),
                false,
            ));
            cols.push(i64_list(
                &rows
                    .iter()
                    .map(|r| r.stats[feat].count as i64)
                    .collect::<Vec<_>>(),
            ));
        }
    }
    Ok(RecordBatch::try_new(Arc::new(Schema::new(fields)), cols)?)
}

/// A parquet file being written and its path in the output.
type Parquet = (ArrowWriter<std::fs::File>, String);

fn close(w: Option<Parquet>) -> crate::Result<()> {
    if let Some((w, rel)) = w {
        w.close().with_context(|| format!("closing {rel}"))?;
    }
    Ok(())
}

/// Writes the LeRobot v3.0 dataset of `dataset` into `out`, streaming it an episode at a
/// time: the parquet writers hold at most a row group of [`ROW_GROUP_BYTES`] and
/// [`EPISODE_BATCH`] episode rows, and the statistics are accumulated.
pub fn write(dataset: &DatasetStream, out: &OutDir) -> crate::Result<StreamSummary> {
    let m = dataset.metadata();
    let dt = control_dt_ns(m)? as f64 * 1e-9;
    let mut cams: Option<Cameras> = None;
    let mut data: Option<Parquet> = None;
    let mut episodes_file: Option<Parquet> = None;
    let (mut file_no, mut files, mut bytes) = (0usize, 0usize, 0u64);
    let mut totals = FeatureStats::new();
    let mut pixels: Vec<StatsAcc> = Vec::new();
    let mut pending: Vec<EpisodeRow> = Vec::new();
    let mut flushed = 0usize;
    let mut frames = 0usize;
    let flush_rows = |pending: &mut Vec<EpisodeRow>,
                      w: &mut Option<Parquet>,
                      flushed: &mut usize|
     -> crate::Result<()> {
        if pending.is_empty() {
            return Ok(());
        }
        let batch = episodes_batch(*flushed, pending)?;
        let rel = chunk_path("meta/episodes", 0);
        if w.is_none() {
            *w = Some((create_parquet(out, &rel, batch.schema())?, rel.clone()));
        }
        if let Some((w, rel)) = w.as_mut() {
            append(w, rel, &batch)?;
        }
        *flushed += pending.len();
        pending.clear();
        Ok(())
    };
    let summary = dataset.for_each_episode_with_images(|i, ep, images| {
        crate::util::signal::check()?;
        if cams.is_none() {
            cams = Some(Cameras::of(images)?);
        }
        let cams = cams.as_ref().context("the cameras")?;
        let e = EpisodeFrames {
            index: i,
            from: frames,
            ep: &ep,
            pngs: cams.pngs(images)?,
        };
        // Data files roll over at the size limit, on episode boundaries.
        let png: usize = e.pngs.iter().flatten().map(Vec::len).sum();
        let b = e.len() as u64 * frame_bytes() + png as u64;
        if data.is_some() && bytes + b > DATA_FILE_MB << 20 {
            close(data.take())?;
            file_no += 1;
            bytes = 0;
        }
        if data.is_none() {
            let rel = chunk_path("data", file_no);
            data = Some((create_parquet(out, &rel, frame_schema(cams))?, rel));
            files += 1;
        }
        if let Some((w, rel)) = data.as_mut() {
            append(w, rel, &frames_batch(&e, cams, dt)?)?;
        }
        bytes += b;
        totals.add(&e, dt);
        // Image statistics as LeRobot keeps them: per channel, over pixels scaled to [0, 1].
        pixels.resize_with(cams.topics.len(), || StatsAcc::new(3));
        for (acc, topic) in pixels.iter_mut().zip(&cams.topics) {
            if let Some(img) = images.get(topic) {
                for p in img.data.chunks_exact(3) {
                    acc.add(&[
                        p[0] as f64 / 255.0,
                        p[1] as f64 / 255.0,
                        p[2] as f64 / 255.0,
                    ]);
                }
            }
        }
        let mut own = FeatureStats::new();
        own.add(&e, dt);
        pending.push(EpisodeRow {
            len: e.len(),
            from: frames,
            file: file_no,
            source: ep.id.source.name(),
            demo_id: ep.id.demo_id,
            k: ep.id.k,
            stats: own.stats(),
        });
        if pending.len() == EPISODE_BATCH {
            flush_rows(&mut pending, &mut episodes_file, &mut flushed)?;
        }
        frames += e.len();
        Ok(())
    })?;
    flush_rows(&mut pending, &mut episodes_file, &mut flushed)?;
    close(data)?;
    close(episodes_file)?;
    write_parquet(out, "meta/tasks.parquet", &tasks_batch()?)?;

    let cams = cams.unwrap_or_default();
    let mut stats: serde_json::Map<String, serde_json::Value> = totals
        .stats()
        .into_iter()
        .map(|(k, s)| (k, s.json()))
        .collect();
    // Shaped (3, 1, 1), as LeRobot keeps image statistics.
    for (key, acc) in cams.keys.iter().zip(&pixels) {
        let s = acc.stats();
        let nest = |v: &[f64]| v.iter().map(|x| json!([[x]])).collect::<Vec<_>>();
        stats.insert(
            key.clone(),
            json!({"min": nest(&s.min), "max": nest(&s.max), "mean": nest(&s.mean),
                   "std": nest(&s.std), "count": [frames]}),
        );
    }
    out.write(
        "meta/stats.json",
        serde_json::to_string_pretty(&stats)?.as_bytes(),
    )?;
    let t = Totals {
        episodes: summary.episodes,
        frames,
        fps: (1.0 / dt).round() as u32,
        files,
        metadata: m,
    };
    out.write(
        "meta/info.json",
        serde_json::to_string_pretty(&info(&t, &cams))?.as_bytes(),
    )?;
    Ok(summary)
}
