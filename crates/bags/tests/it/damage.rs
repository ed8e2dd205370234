//! Truncated and corrupted files: every reader entry point gives a clear error naming the file
//! (and offset), never a panic; `recover` keeps exactly the chunks that are whole; `check`
//! notices every single flipped byte (the data-section and summary CRCs cover them all).

use crate::common::*;
use lfgp_bags::{BagReader, Error, check, recover};
use std::path::{Path, PathBuf};

struct Original {
    dir: PathBuf,
    bytes: Vec<u8>,
    /// (chunk start, chunk end, messages in it), in file order.
    chunks: Vec<(u64, u64, u64)>,
    total: u64,
}

fn original(tmp: &TempDir) -> Original {
    let dir = tmp.join("orig");
    Demo::build().write(&dir, demo_options().chunk_size(2048));
    let bytes = std::fs::read(dir.join("orig_0.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut chunks: Vec<(u64, u64, u64)> = summary
        .chunk_indexes
        .iter()
        .map(|c| (c.chunk_start_offset, c.chunk_start_offset + c.chunk_length, summary.stream_chunk(&bytes, c).unwrap().count() as u64))
        .collect();
    chunks.sort_unstable();
    assert!(chunks.len() >= 8, "the test needs many chunks, got {}", chunks.len());
    let total = chunks.iter().map(|c| c.2).sum();
    Original { dir, bytes, chunks, total }
}

/// A copy of the bag with its file replaced by `bytes`.
fn damaged_copy(tmp: &TempDir, o: &Original, name: &str, bytes: &[u8]) -> (PathBuf, PathBuf) {
    let dir = tmp.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    let meta = std::fs::read_to_string(o.dir.join("metadata.yaml")).unwrap();
    std::fs::write(dir.join("metadata.yaml"), meta.replace("orig_0.mcap", &format!("{name}_0.mcap"))).unwrap();
    let file = dir.join(format!("{name}_0.mcap"));
    std::fs::write(&file, bytes).unwrap();
    (dir, file)
}

fn names_file(e: &Error, file: &Path) {
    let text = e.to_string();
    let name = file.file_name().unwrap().to_string_lossy();
    assert!(text.contains(name.as_ref()), "error does not name {name}: {text}");
}

/// Every read path on a damaged bag: errors must name the file; nothing may panic.
fn read_everything(dir: &Path) -> Result<u64, Error> {
    let reader = BagReader::open(dir)?;
    let mut n = 0;
    for m in reader.messages()? {
        m?;
        n += 1;
    }
    reader.info()?;
    Ok(n)
}

#[test]
fn truncated_files_give_clear_errors_and_recover_keeps_whole_chunks() {
    let tmp = TempDir::new("truncate");
    let o = original(&tmp);
    let len = o.bytes.len() as u64;
    let (c3_start, c3_end, _) = o.chunks[3];
    let mut cuts = vec![
        0,
        3,
        8,
        12,
        30,
        o.chunks[0].0,
        o.chunks[0].0 + 5,
        c3_start,
        c3_start + 20,
        (c3_start + c3_end) / 2,
        c3_end,
        c3_end + 3,
        len - 30,
        len - 8,
        len - 1,
    ];
    cuts.extend((1..10).map(|i| len * i / 10));
    for (i, cut) in cuts.into_iter().enumerate() {
        let name = format!("cut{i}");
        let (dir, file) = damaged_copy(&tmp, &o, &name, &o.bytes[..cut as usize]);
        let err = read_everything(&dir).expect_err(&format!("a file cut at {cut} of {len} must not read as complete"));
        names_file(&err, &file);
        assert!(matches!(err, Error::Unfinished { .. } | Error::Corrupt { .. }), "cut at {cut}: {err}");
        let err = check(&dir).expect_err("check must refuse a truncated file");
        names_file(&err, &file);

        // Recovery keeps exactly the chunks that lie wholly before the cut.
        let whole: u64 = o.chunks.iter().filter(|c| c.1 <= cut).map(|c| c.2).sum();
        match recover(&dir) {
            Ok(report) => {
                assert_eq!(report.messages_kept(), whole, "cut at {cut}: {report:?}");
                assert!(report.messages_kept() <= o.total);
                let checked = check(&dir).unwrap();
                assert_eq!(checked.messages, whole);
                assert_eq!(read_everything(&dir).unwrap(), whole);
            }
            Err(e) => {
                assert_eq!(whole, 0, "cut at {cut}: recovery failed with {e} although {whole} messages were whole");
                names_file_or_dir(&e, &file);
                // A failed recovery leaves the file where it was.
                assert!(file.exists());
            }
        }
    }
}

fn names_file_or_dir(e: &Error, file: &Path) {
    let text = e.to_string();
    let dir = file.parent().unwrap().file_name().unwrap().to_string_lossy().into_owned();
    assert!(text.contains(&dir), "error names neither file nor bag: {text}");
}

#[test]
fn a_cut_inside_a_chunk_is_reported_with_its_offset() {
    let tmp = TempDir::new("offset");
    let o = original(&tmp);
    let (start, end, _) = o.chunks[2];
    let (dir, file) = damaged_copy(&tmp, &o, "mid", &o.bytes[..((start + end) / 2) as usize]);
    let err = BagReader::open(&dir).err().unwrap();
    match &err {
        Error::Corrupt { file: f, offset, what } => {
            assert_eq!(f, &file);
            assert_eq!(*offset, start, "{what}");
            assert!(what.contains("declares"), "{what}");
        }
        other => panic!("expected Corrupt at the chunk, got {other}"),
    }
    let report = recover(&dir).unwrap();
    let f = &report.files[0];
    assert_eq!(f.bytes_dropped, (start + end) / 2 - start, "{f:?}");
    assert!(f.problems.iter().any(|p| p.contains(&format!("byte {start}"))), "{f:?}");
}

#[test]
fn flipped_bytes_are_caught_by_check_and_never_panic() {
    let tmp = TempDir::new("flip");
    let o = original(&tmp);
    let len = o.bytes.len();
    let mut positions: Vec<usize> = (0..len).step_by(len / 150).collect();
    for &(s, e, _) in &o.chunks[..3] {
        positions.extend([
            s as usize,
            s as usize + 1,
            s as usize + 9,
            s as usize + 20,
            s as usize + 33,
            s as usize + 45,
            (s as usize + e as usize) / 2,
            e as usize,
        ]);
    }
    positions.extend([len - 1, len - 9, len - 17, len - 25, len - 29, len - 30]);
    positions.retain(|&p| p < len);
    let mut recovered = 0;
    for (i, pos) in positions.into_iter().enumerate() {
        let mut bytes = o.bytes.clone();
        bytes[pos] ^= 0xA5;
        let name = format!("flip{i}");
        let (dir, file) = damaged_copy(&tmp, &o, &name, &bytes);
        let err = check(&dir).expect_err(&format!("check must notice the byte flipped at {pos}"));
        names_file(&err, &file);
        if let Err(e) = read_everything(&dir) {
            names_file(&e, &file);
        }
        match recover(&dir) {
            Ok(report) => {
                recovered += 1;
                assert!(report.messages_kept() <= o.total);
                // What recovery keeps is valid... unless the damage is in a message's payload
                // inside a chunk written without CRC, which we never write; so check passes.
                if report.files.iter().any(|f| f.action != lfgp_bags::RecoveryAction::Intact) {
                    check(&dir).unwrap_or_else(|e| panic!("flip at {pos}: recovered bag fails check: {e}"));
                }
            }
            Err(e) => names_file_or_dir(&e, &file),
        }
    }
    assert!(recovered > 0);
}

#[test]
fn not_a_bag_at_all() {
    let tmp = TempDir::new("junk");
    let junk = tmp.join("junk.mcap");
    std::fs::write(&junk, b"hello").unwrap();
    let err = BagReader::open(&junk).err().unwrap();
    assert!(matches!(err, Error::Corrupt { offset: 0, .. }), "{err}");
    names_file(&err, &junk);
    std::fs::write(&junk, b"").unwrap();
    assert!(BagReader::open(&junk).is_err());
    assert!(check(&junk).is_err());
    assert!(matches!(BagReader::open(tmp.join("missing")), Err(Error::NotABag { .. })));
    let empty = tmp.join("empty");
    std::fs::create_dir(&empty).unwrap();
    assert!(matches!(BagReader::open(&empty), Err(Error::NotABag { .. })));
    std::fs::write(empty.join("metadata.yaml"), "rosbag2_bagfile_information: [1, 2]\n").unwrap();
    let err = BagReader::open(&empty).err().unwrap();
    assert!(matches!(err, Error::Metadata { .. }), "{err}");
}
