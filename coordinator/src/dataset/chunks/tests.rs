//! [`McapOut`] against the mcap crate: the same calls through both, the same bytes.

use super::*;

/// Writes the same file through the mcap crate and through [`McapOut`] with `threads`
/// compression threads (started after the schemas and channels if `late`, as the dataset
/// writer starts them): schemas (one added twice), channels (one without a schema, one
/// without messages), messages of varied sizes over many chunks (some larger than an LZ4
/// block, one larger than a chunk), a flush mid-file, two metadata records.
fn both(threads: usize, late: bool, messages: usize) -> (Vec<u8>, Vec<u8>) {
    let opts = mcap::WriteOptions::new()
        .disable_seeking(true)
        .compression(Some(mcap::Compression::Lz4))
        .profile("p")
        .library("lib 1");
    let mut theirs =
        mcap::Writer::with_options(std::io::Cursor::new(Vec::new()), opts).expect("crate");
    let early = if late { 0 } else { threads };
    let mut ours = McapOut::new(Vec::new(), "p", "lib 1", early).expect("ours");
    let mut meta = BTreeMap::new();
    meta.insert("k".to_string(), "v".to_string());
    let none = BTreeMap::new();
    let s1 = theirs.add_schema("a/A", "ros2msg", b"int32 x").expect("s");
    assert_eq!(
        ours.add_schema("a/A", "ros2msg", b"int32 x").expect("s"),
        s1
    );
    let s2 = theirs.add_schema("b/B", "ros2msg", b"").expect("s");
    assert_eq!(ours.add_schema("b/B", "ros2msg", b"").expect("s"), s2);
    assert_eq!(
        ours.add_schema("a/A", "ros2msg", b"int32 x").expect("s"),
        s1
    );
    let mut chans = Vec::new();
    // The last two: without a schema, and without messages.
    let topics = [
        (s1, "/a"),
        (s2, "/b"),
        (s1, "/c"),
        (0, "/raw"),
        (s2, "/quiet"),
    ];
    for (i, (s, topic)) in topics.into_iter().enumerate() {
        let m = if i == 1 { &meta } else { &none };
        let c = theirs.add_channel(s, topic, "cdr", m).expect("c");
        assert_eq!(ours.add_channel(s, topic, "cdr", m).expect("c"), c);
        chans.push(c);
    }
    if late {
        ours.compress_on(threads).expect("threads");
    }
    let mut x = 0x9e37_79b9u32;
    for i in 0..messages {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        // Mostly small records, some of 70 kB (past an LZ4 block), some empty, a few of
        // 200 kB, and one larger than a chunk.
        let n = match x % 50 {
            _ if i == messages / 2 => 900_000,
            0 => 70_000,
            1 => 0,
            2 if i % 7 == 0 => 200_000,
            k => 20 + 9 * k as usize,
        };
        // Half-random bytes: LZ4 finds some matches, and the file runs to many chunks.
        let mut y = x | 1;
        let data: Vec<u8> = (0..n)
            .map(|j| {
                y ^= y << 13;
                y ^= y >> 17;
                y ^= y << 5;
                if j % 2 == 0 {
                    (y % 251) as u8
                } else {
                    (j % 13) as u8
                }
            })
            .collect();
        let h = MessageHeader {
            channel_id: chans[i % 4],
            sequence: i as u32,
            log_time: 1_000 * i as u64 + u64::from(x % 3),
            publish_time: 7 * i as u64,
        };
        theirs.write_to_known_channel(&h, &data).expect("m");
        ours.write_to_known_channel(&h, &data).expect("m");
        if i == messages / 3 {
            theirs.flush().expect("f");
            ours.flush().expect("f");
        }
    }
    let m = mcap::records::Metadata {
        name: "vfaug".into(),
        metadata: meta.clone(),
    };
    theirs.write_metadata(&m).expect("meta");
    ours.write_metadata("vfaug", &meta).expect("meta");
    let m2 = mcap::records::Metadata {
        name: "second".into(),
        metadata: BTreeMap::new(),
    };
    theirs.write_metadata(&m2).expect("meta");
    ours.write_metadata("second", &BTreeMap::new())
        .expect("meta");
    theirs.finish().expect("finish");
    let theirs = theirs.into_inner().into_inner();
    let ours = ours.finish().expect("finish");
    (theirs, ours)
}

/// The summary's schemas and channels in id order: the crate writes them in `HashMap`
/// order, which `writer::canonicalize_summary` sorts afterwards.
fn canonical(bytes: Vec<u8>) -> Vec<u8> {
    let dir = std::env::temp_dir().join(format!(
        "vfaug-chunks-{}-{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    std::fs::create_dir_all(&dir).expect("dir");
    let p = dir.join("f.mcap");
    std::fs::write(&p, bytes).expect("w");
    let f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(&p)
        .expect("open");
    crate::dataset::writer::canonicalize_summary(&f).expect("canonical");
    let out = std::fs::read(&p).expect("r");
    let _ = std::fs::remove_dir_all(&dir);
    out
}

/// Also the regression of a first version: threads started after the setup records closed
/// the chunk that held them, and the pool's datasets differed from in-process.
#[test]
fn the_crates_bytes_on_one_thread_and_on_several() {
    for (threads, late) in [(0, false), (1, false), (3, false), (2, true)] {
        let (theirs, ours) = both(threads, late, 6_000);
        assert!(
            theirs.len() > 3 << 20,
            "{} bytes: want many chunks",
            theirs.len()
        );
        let theirs = canonical(theirs);
        assert_eq!(theirs.len(), ours.len(), "{threads} threads");
        let first = theirs.iter().zip(&ours).position(|(a, b)| a != b);
        assert_eq!(first, None, "{threads} threads: first difference");
        assert_eq!(canonical(ours.clone()), ours, "ours is in canonical order");
    }
}

#[test]
fn an_empty_file_is_the_crates_too() {
    let (theirs, ours) = both(2, true, 0);
    assert_eq!(canonical(theirs), ours);
}
