//! TUM RGB-D folders: write → read round trip, association, and every bad input.

// Helpers outside #[test] functions unwrap too: a failing unwrap is a failing test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::fs;

use common::{camera, frame, write_folder, TempDir, H, W};
use ipercept_rgbd::png_io::{read_mask_png, write_depth_png, write_mask_png, write_rgb_png};
use ipercept_rgbd::{TumError, TumReader, TumReaderParams, TumWriter};
use vision_core::image::{depth_m_from_tum_pixel, tum_from_depth_m_pixel, Image};
use vision_core::source::FrameSource;

/// The largest error of a valid depth after a round trip: half the 1/5000 m TUM quantum, plus the
/// f32 representation error of the input near a rounding tie (a few ulps at 13 m).
const DEPTH_ROUND_TRIP_TOL_M: f32 = 0.5 / 5000.0 + 1e-6;

fn open(dir: &std::path::Path) -> Result<TumReader, TumError> {
    TumReader::open(dir, camera())
}

fn read_all(reader: &mut TumReader) -> Vec<vision_core::source::RgbdFrame> {
    std::iter::from_fn(|| reader.next_frame())
        .map(Result::unwrap)
        .collect()
}

#[test]
fn write_then_read_is_exact() {
    let tmp = TempDir::new("roundtrip");
    let dir = tmp.path().join("rec");
    let mut w = TumWriter::create(&dir).unwrap();
    // TUM-like absolute timestamps: exact at 6 decimals.
    let stamps = [
        1305031102.175304,
        1305031102.211214,
        1305031102.243211,
        1305031103.0,
    ];
    let mut written = Vec::new();
    for (i, &t) in stamps.iter().enumerate() {
        let f = frame(i as u64, t);
        let mask = Image::from_vec(W, H, common::noise(50 + i as u64, W * H)).unwrap();
        let index = w
            .write_frame(&f, (i % 2 == 0).then(|| mask.view()))
            .unwrap();
        assert_eq!(index, i);
        written.push((f, mask));
    }
    assert_eq!(w.frames_written(), 4);
    drop(w);

    let rgb_txt = fs::read_to_string(dir.join("rgb.txt")).unwrap();
    assert!(rgb_txt.contains("1305031102.175304 rgb/1305031102.175304.png\n"));
    assert!(fs::read_to_string(dir.join("associations.txt"))
        .unwrap()
        .contains("1305031103.000000 rgb/1305031103.000000.png 1305031103.000000 depth/1305031103.000000.png\n"));
    for sub in ["rgb", "depth", "mask"] {
        for entry in fs::read_dir(dir.join(sub)).unwrap() {
            let name = entry.unwrap().file_name();
            assert!(
                !name.to_string_lossy().ends_with(".tmp"),
                "{name:?} left behind"
            );
        }
    }

    let mut reader = open(&dir).unwrap();
    assert!(reader.warnings().is_empty(), "{:?}", reader.warnings());
    assert_eq!(reader.intrinsics(), camera());
    let back = read_all(&mut reader);
    assert_eq!(back.len(), stamps.len());
    for (i, ((f, mask), b)) in written.iter().zip(&back).enumerate() {
        assert_eq!(b.t_secs, stamps[i]);
        assert_eq!(b.rgb, f.rgb, "RGB bytes of frame {i}");
        for (&m, &r) in f.depth_m.data().iter().zip(b.depth_m.data()) {
            let expected = depth_m_from_tum_pixel(tum_from_depth_m_pixel(m));
            assert_eq!(r.to_bits(), expected.to_bits(), "depth {m} of frame {i}");
            if m > 0.0 && m <= 13.107 {
                assert!((r - m).abs() <= DEPTH_ROUND_TRIP_TOL_M, "{m} -> {r}");
            } else {
                assert!(r.is_nan(), "{m} must read back as no depth");
            }
        }
        let mask_path = dir.join(format!("mask/{i:06}.png"));
        if i % 2 == 0 {
            assert_eq!(&read_mask_png(&mask_path).unwrap(), mask);
        } else {
            assert!(!mask_path.exists());
        }
    }
    // Written depth is re-read bit-exactly, so a second round trip changes nothing.
    let dir2 = tmp.path().join("rec2");
    let mut w = TumWriter::create(&dir2).unwrap();
    for b in &back {
        w.write_frame(b, None).unwrap();
    }
    let again = read_all(&mut open(&dir2).unwrap());
    assert_eq!(again.len(), back.len());
    for (a, b) in again.iter().zip(&back) {
        assert_eq!((a.t_secs, &a.rgb), (b.t_secs, &b.rgb));
        // Bitwise, so that NaN (no depth) compares equal to NaN.
        let bits = |f: &vision_core::source::RgbdFrame| -> Vec<u32> {
            f.depth_m.data().iter().map(|d| d.to_bits()).collect()
        };
        assert_eq!(bits(a), bits(b));
    }
}

#[test]
fn writer_rejects_bad_frames() {
    let tmp = TempDir::new("writer");
    let mut w = TumWriter::create(tmp.path()).unwrap();
    w.write_frame(&frame(0, 1.0), None).unwrap();
    for t in [1.0, 0.5, 1.0000004, f64::NAN, f64::INFINITY] {
        let e = w.write_frame(&frame(1, t), None).unwrap_err();
        assert!(matches!(e, TumError::InvalidFrame { .. }), "{t}: {e}");
        assert!(e.to_string().contains("rgb"), "{e}");
    }
    let mut f = frame(1, 2.0);
    f.depth_m = Image::new(W + 1, H, 1.0).unwrap();
    let e = w.write_frame(&f, None).unwrap_err();
    assert!(matches!(e, TumError::InvalidFrame { .. }));
    assert!(e.to_string().contains("depth"), "{e}");
    let small = Image::new(2, 2, 0u8).unwrap();
    let e = w
        .write_frame(&frame(1, 2.0), Some(small.view()))
        .unwrap_err();
    assert!(e.to_string().contains("000001.png"), "{e}");
    // Nothing of the rejected frames reached the lists.
    assert_eq!(open(tmp.path()).unwrap().len(), 1);
}

#[test]
fn nearest_timestamp_association_without_associations_txt() {
    let tmp = TempDir::new("assoc");
    let dir = tmp.path();
    let frames = write_folder(dir, 6, 100.0);
    fs::remove_file(dir.join("associations.txt")).unwrap();
    // Depth timestamps jittered by a few ms around the RGB ones; the last one is 50 ms off.
    let jitter = [0.004, -0.007, 0.009, -0.003, 0.0, 0.05];
    let mut depth_txt = String::from("# depth maps\n");
    for (f, j) in frames.iter().zip(jitter) {
        let stamp = format!("{:.6}", f.t_secs);
        depth_txt += &format!("{:.6} depth/{stamp}.png\n", f.t_secs + j);
    }
    fs::write(dir.join("depth.txt"), depth_txt).unwrap();

    let mut reader = open(dir).unwrap();
    let pairs = reader.frames().to_vec();
    assert_eq!(pairs.len(), 5);
    for (p, (f, j)) in pairs.iter().zip(frames.iter().zip(jitter)) {
        assert_eq!(p.t_rgb, format!("{:.6}", f.t_secs).parse::<f64>().unwrap());
        assert!((p.t_depth - p.t_rgb - j).abs() < 1e-6);
        assert_eq!(p.depth.file_name(), p.rgb.file_name());
    }
    assert_eq!(reader.warnings().len(), 1, "{:?}", reader.warnings());
    assert!(reader.warnings()[0].contains("rgb.txt"));
    assert!(reader.warnings()[0].contains("1 of 6"));
    let back = read_all(&mut reader);
    for (b, f) in back.iter().zip(&frames) {
        assert_eq!(b.rgb, f.rgb);
    }

    // A tighter gap drops the frames jittered by more than 5 ms.
    let reader = TumReader::open_with(
        dir,
        camera(),
        TumReaderParams {
            max_gap_secs: 0.005,
        },
    )
    .unwrap();
    assert_eq!(reader.len(), 3);
}

#[test]
fn associations_txt_decides_the_pairs() {
    let tmp = TempDir::new("assoc-file");
    let dir = tmp.path();
    let frames = write_folder(dir, 3, 0.0);
    let names: Vec<String> = frames.iter().map(|f| format!("{:.6}", f.t_secs)).collect();
    // Pair RGB 0 with depth 2 and RGB 2 with depth 0; leave RGB 1 out.
    fs::write(
        dir.join("associations.txt"),
        format!(
            "{a} rgb/{a}.png {c} depth/{c}.png\n{c} rgb/{c}.png {a} depth/{a}.png\n",
            a = names[0],
            c = names[2]
        ),
    )
    .unwrap();
    let mut reader = open(dir).unwrap();
    assert_eq!(reader.len(), 2);
    let back = read_all(&mut reader);
    assert_eq!(back[0].rgb, frames[0].rgb);
    assert_eq!(back[0].t_secs, 0.0);
    assert_eq!(back[1].rgb, frames[2].rgb);
}

#[test]
fn missing_folder() {
    let tmp = TempDir::new("nofolder");
    let dir = tmp.path().join("does-not-exist");
    let e = open(&dir).unwrap_err();
    assert!(matches!(e, TumError::MissingFolder { .. }), "{e}");
    assert!(e.to_string().contains("does-not-exist"), "{e}");
}

#[test]
fn missing_rgb_txt() {
    let tmp = TempDir::new("norgbtxt");
    write_folder(tmp.path(), 2, 0.0);
    fs::remove_file(tmp.path().join("rgb.txt")).unwrap();
    let e = open(tmp.path()).unwrap_err();
    assert!(matches!(e, TumError::MissingList { .. }), "{e}");
    assert!(e.to_string().contains("rgb.txt"), "{e}");
}

#[test]
fn missing_depth_txt() {
    let tmp = TempDir::new("nodepthtxt");
    write_folder(tmp.path(), 2, 0.0);
    fs::remove_file(tmp.path().join("depth.txt")).unwrap();
    let e = open(tmp.path()).unwrap_err();
    assert!(matches!(e, TumError::MissingList { .. }), "{e}");
    assert!(e.to_string().contains("depth.txt"), "{e}");
}

#[test]
fn invalid_gap_is_an_error() {
    let tmp = TempDir::new("badgap");
    write_folder(tmp.path(), 1, 0.0);
    for gap in [f64::NAN, -0.01] {
        let params = TumReaderParams { max_gap_secs: gap };
        let e = TumReader::open_with(tmp.path(), camera(), params).unwrap_err();
        assert!(matches!(e, TumError::InvalidParams { .. }), "{e}");
        assert!(e.to_string().contains("max_gap_secs"), "{e}");
    }
}

#[test]
fn malformed_lines() {
    let tmp = TempDir::new("malformed");
    let dir = tmp.path();
    write_folder(dir, 2, 0.0);
    let good = fs::read_to_string(dir.join("rgb.txt")).unwrap();
    let n_lines = good.lines().count();
    for (bad, what) in [
        ("0.5\n", "fields"),
        ("abc rgb/x.png\n", "not a finite number"),
        ("nan rgb/x.png\n", "not a finite number"),
        ("0.5 rgb/x.png extra\n", "fields"),
    ] {
        fs::write(dir.join("rgb.txt"), format!("{good}{bad}")).unwrap();
        let e = open(dir).unwrap_err();
        match &e {
            TumError::MalformedLine { line, .. } => assert_eq!(*line, n_lines + 1),
            _ => panic!("{bad}: {e}"),
        }
        let msg = e.to_string();
        assert!(msg.contains(&format!("rgb.txt:{}", n_lines + 1)), "{msg}");
        assert!(msg.contains(what), "{msg}");
    }
    fs::write(dir.join("rgb.txt"), good).unwrap();
    fs::write(dir.join("associations.txt"), "0.0 rgb/0.000000.png 0.0\n").unwrap();
    let e = open(dir).unwrap_err();
    assert!(matches!(e, TumError::MalformedLine { line: 1, .. }), "{e}");
    assert!(e.to_string().contains("associations.txt:1"), "{e}");
}

#[test]
fn listed_frame_missing() {
    let tmp = TempDir::new("missingframe");
    let dir = tmp.path();
    write_folder(dir, 3, 0.0);
    let victim = dir.join("depth/0.033333.png");
    fs::remove_file(&victim).unwrap();
    let e = open(dir).unwrap_err();
    match &e {
        TumError::MissingFrameFile { path, list, .. } => {
            assert_eq!(path, &victim);
            assert!(list.ends_with("depth.txt"));
        }
        _ => panic!("{e}"),
    }
    let msg = e.to_string();
    assert!(
        msg.contains("depth/0.033333.png") && msg.contains("depth.txt:5"),
        "{msg}"
    );
}

#[test]
fn corrupt_png_is_an_error_and_the_reader_goes_on() {
    let tmp = TempDir::new("corrupt");
    let dir = tmp.path();
    let frames = write_folder(dir, 3, 0.0);
    let victim = dir.join("rgb/0.000000.png");
    fs::write(&victim, b"this is not a PNG file at all").unwrap();
    let mut reader = open(dir).unwrap();
    let e = reader.next_frame().unwrap().unwrap_err();
    assert!(matches!(e, TumError::CorruptPng { .. }), "{e}");
    assert!(e.to_string().contains("rgb/0.000000.png"), "{e}");
    assert_eq!(reader.next_frame().unwrap().unwrap().rgb, frames[1].rgb);
}

#[test]
fn truncated_png() {
    let tmp = TempDir::new("truncated");
    let dir = tmp.path();
    write_folder(dir, 2, 0.0);
    let victim = dir.join("depth/0.033333.png");
    let bytes = fs::read(&victim).unwrap();
    fs::write(&victim, &bytes[..bytes.len() / 2]).unwrap();
    let mut reader = open(dir).unwrap();
    assert!(reader.next_frame().unwrap().is_ok());
    let e = reader.next_frame().unwrap().unwrap_err();
    assert!(matches!(e, TumError::CorruptPng { .. }), "{e}");
    assert!(e.to_string().contains("depth/0.033333.png"), "{e}");
    assert!(reader.next_frame().is_none());
}

#[test]
fn eight_bit_depth_is_an_error() {
    let tmp = TempDir::new("depth8");
    let dir = tmp.path();
    write_folder(dir, 1, 0.0);
    let victim = dir.join("depth/0.000000.png");
    write_mask_png(&victim, Image::new(W, H, 100u8).unwrap().view()).unwrap();
    let e = open(dir).unwrap().next_frame().unwrap().unwrap_err();
    assert!(
        matches!(e, TumError::UnsupportedDepthFormat { bit_depth: 8, .. }),
        "{e}"
    );
    let msg = e.to_string();
    assert!(
        msg.contains("depth/0.000000.png") && msg.contains("16-bit"),
        "{msg}"
    );
}

/// Writes a PNG with the given colour type and depth (raw samples) through the `png` crate.
fn write_raw_png(
    path: &std::path::Path,
    color: png::ColorType,
    depth: png::BitDepth,
    samples: &[u8],
) {
    let file = fs::File::create(path).unwrap();
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), W as u32, H as u32);
    enc.set_color(color);
    enc.set_depth(depth);
    let mut w = enc.write_header().unwrap();
    w.write_image_data(samples).unwrap();
    w.finish().unwrap();
}

#[test]
fn rgb_formats() {
    let tmp = TempDir::new("rgbformats");
    let dir = tmp.path();
    write_folder(dir, 1, 0.0);
    let victim = dir.join("rgb/0.000000.png");
    // 16-bit RGB is rejected.
    write_raw_png(
        &victim,
        png::ColorType::Rgb,
        png::BitDepth::Sixteen,
        &[7; W * H * 6],
    );
    let e = open(dir).unwrap().next_frame().unwrap().unwrap_err();
    assert!(
        matches!(e, TumError::UnsupportedRgbFormat { bit_depth: 16, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("rgb/0.000000.png"), "{e}");
    // 8-bit RGBA: alpha dropped.
    let rgba: Vec<u8> = (0..W * H).flat_map(|i| [i as u8, 2, 3, 9]).collect();
    write_raw_png(&victim, png::ColorType::Rgba, png::BitDepth::Eight, &rgba);
    let f = open(dir).unwrap().next_frame().unwrap().unwrap();
    assert_eq!(f.rgb.get(5, 0), Some([5, 2, 3]));
    // 8-bit gray: expanded to R = G = B.
    write_raw_png(
        &victim,
        png::ColorType::Grayscale,
        png::BitDepth::Eight,
        &[42; W * H],
    );
    let f = open(dir).unwrap().next_frame().unwrap().unwrap();
    assert!(f.rgb.data().iter().all(|&p| p == [42, 42, 42]));
}

#[test]
fn rgb_depth_size_mismatch() {
    let tmp = TempDir::new("sizemismatch");
    let dir = tmp.path();
    write_folder(dir, 1, 0.0);
    let victim = dir.join("depth/0.000000.png");
    write_depth_png(&victim, Image::new(W, H + 1, 5000u16).unwrap().view()).unwrap();
    let e = open(dir).unwrap().next_frame().unwrap().unwrap_err();
    match &e {
        TumError::SizeMismatch {
            rgb_size,
            depth_size,
            ..
        } => {
            assert_eq!(*rgb_size, (W, H));
            assert_eq!(*depth_size, (W, H + 1));
        }
        _ => panic!("{e}"),
    }
    let msg = e.to_string();
    assert!(
        msg.contains("depth/0.000000.png") && msg.contains("rgb/0.000000.png"),
        "{msg}"
    );
    // The same through write_rgb_png: a wider RGB image.
    write_depth_png(&victim, Image::new(W, H, 5000u16).unwrap().view()).unwrap();
    write_rgb_png(
        &dir.join("rgb/0.000000.png"),
        Image::new(W + 2, H, [0u8; 3]).unwrap().view(),
    )
    .unwrap();
    let e = open(dir).unwrap().next_frame().unwrap().unwrap_err();
    assert!(matches!(e, TumError::SizeMismatch { .. }), "{e}");
}

#[test]
fn unsorted_and_duplicate_timestamps_are_skipped_with_warnings() {
    let tmp = TempDir::new("unsorted");
    let dir = tmp.path();
    let frames = write_folder(dir, 4, 0.0);
    fs::remove_file(dir.join("associations.txt")).unwrap();
    // rgb.txt: frame 0, 1, 1 again (duplicate), 0 (before), 2, 3.
    let names: Vec<String> = frames.iter().map(|f| format!("{:.6}", f.t_secs)).collect();
    let line = |i: usize| format!("{n} rgb/{n}.png\n", n = names[i]);
    let rgb_txt = format!(
        "# header\n{}{}{}{}{}{}",
        line(0),
        line(1),
        line(1),
        line(0),
        line(2),
        line(3)
    );
    fs::write(dir.join("rgb.txt"), rgb_txt).unwrap();
    let mut reader = open(dir).unwrap();
    let warnings = reader.warnings().to_vec();
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    assert!(
        warnings[0].contains("rgb.txt:4") && warnings[0].contains("duplicates"),
        "{warnings:?}"
    );
    assert!(
        warnings[1].contains("rgb.txt:5") && warnings[1].contains("before"),
        "{warnings:?}"
    );
    let back = read_all(&mut reader);
    assert_eq!(back.len(), 4);
    for (b, f) in back.iter().zip(&frames) {
        assert_eq!(b.rgb, f.rgb);
    }

    // Duplicates in depth.txt too.
    let depth_txt = fs::read_to_string(dir.join("depth.txt")).unwrap();
    let last = depth_txt.lines().last().unwrap().to_string();
    fs::write(dir.join("depth.txt"), format!("{depth_txt}{last}\n")).unwrap();
    let reader = open(dir).unwrap();
    assert_eq!(reader.warnings().len(), 3);
    assert!(reader.warnings()[2].contains("depth.txt"));
    assert_eq!(reader.len(), 4);
}

#[test]
fn a_crash_mid_frame_leaves_earlier_frames_readable() {
    let tmp = TempDir::new("crash");
    let dir = tmp.path();
    let mut w = TumWriter::create(dir).unwrap();
    let frames: Vec<_> = (0..2).map(|i| frame(i, f64::from(i as u8))).collect();
    for f in &frames {
        w.write_frame(f, None).unwrap();
    }
    // A crash: the writer is never dropped, and a PNG of the next frame was half written under
    // its temporary name.
    std::mem::forget(w);
    fs::write(dir.join("rgb/.2.000000.png.tmp"), b"\x89PNG\r\n\x1a\n half").unwrap();
    let mut reader = open(dir).unwrap();
    assert!(reader.warnings().is_empty());
    let back = read_all(&mut reader);
    assert_eq!(back.len(), 2);
    for (b, f) in back.iter().zip(&frames) {
        assert_eq!(b.rgb, f.rgb);
    }
}

#[test]
fn the_rgb_reader_reads_colour_alone_and_names_what_is_missing() {
    let tmp = TempDir::new("rgb-only");
    let dir = tmp.path().join("rec");
    let mut w = TumWriter::create(&dir).unwrap();
    let frames: Vec<_> = (0..3).map(|i| frame(i, 10.0 + i as f64)).collect();
    for f in &frames {
        w.write_frame(f, None).unwrap();
    }
    drop(w);
    // Depth is not needed.
    fs::remove_dir_all(dir.join("depth")).unwrap();
    fs::remove_file(dir.join("depth.txt")).unwrap();
    let r = ipercept_rgbd::RgbReader::open(&dir).unwrap();
    assert_eq!(r.len(), 3);
    for (i, f) in frames.iter().enumerate() {
        let (t, rgb) = r.read(i).unwrap();
        assert_eq!((t, &rgb), (f.t_secs, &f.rgb));
    }
    // A corrupt frame is an error naming it; the others still read.
    let bad = r.frames()[1].1.clone();
    fs::write(&bad, b"not a png").unwrap();
    let e = r.read(1).unwrap_err().to_string();
    assert!(e.contains(&bad.display().to_string()), "{e}");
    assert!(r.read(2).is_ok());
    // No list, no folder.
    fs::remove_file(dir.join("rgb.txt")).unwrap();
    assert!(matches!(
        ipercept_rgbd::RgbReader::open(&dir),
        Err(TumError::MissingList { .. })
    ));
    assert!(matches!(
        ipercept_rgbd::RgbReader::open(tmp.path().join("nowhere")),
        Err(TumError::MissingFolder { .. })
    ));
}
