//! Weights that are not XFeat's are refused with an error naming the file and the tensor.

use std::path::{Path, PathBuf};

use vo_xfeat::{weights_path, XFeat, XFeatError};

fn testdata(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("testdata")
        .join(name)
}

fn load_err(path: &Path) -> XFeatError {
    match XFeat::load(path, 1) {
        Ok(_) => panic!("{} loaded", path.display()),
        Err(e) => e,
    }
}

#[test]
fn a_missing_file_names_setup_sh() {
    let path = Path::new("/nonexistent/xfeat.pt");
    let e = load_err(path);
    assert!(matches!(e, XFeatError::WeightsMissing { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("/nonexistent/xfeat.pt") && msg.contains("scripts/setup.sh"),
        "{msg}"
    );
    assert!(e.is_input_error());
}

#[test]
fn a_truncated_archive_is_unreadable() {
    let full = weights_path(None);
    let bytes = std::fs::read(&full)
        .unwrap_or_else(|e| panic!("{}: {e}; run scripts/setup.sh", full.display()));
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join("truncated.pt");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    let e = load_err(&cut);
    assert!(matches!(e, XFeatError::WeightsUnreadable { .. }), "{e:?}");
    assert!(e.to_string().contains("truncated.pt"), "{e}");
    let garbage = dir.path().join("garbage.pt");
    std::fs::write(&garbage, b"not a zip archive").unwrap();
    assert!(matches!(
        load_err(&garbage),
        XFeatError::WeightsUnreadable { .. }
    ));
}

#[test]
fn a_tensor_of_the_wrong_shape_is_named_with_both_shapes() {
    let e = load_err(&testdata("wrong-shape.pt"));
    match &e {
        XFeatError::WeightShape {
            key,
            expected,
            found,
            ..
        } => {
            assert_eq!(key, "block1.0.layer.0.weight");
            assert_eq!(expected, &[4, 1, 3, 3]);
            assert_eq!(found, &[4, 1, 5, 5]);
        }
        other => panic!("{other:?}"),
    }
    assert!(e.to_string().contains("wrong-shape.pt"), "{e}");
}

#[test]
fn a_missing_tensor_is_named() {
    let e = load_err(&testdata("missing-layer.pt"));
    match &e {
        XFeatError::WeightMissing { key, .. } => assert_eq!(key, "block1.0.layer.0.weight"),
        other => panic!("{other:?}"),
    }
}
