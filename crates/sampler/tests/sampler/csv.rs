//! CSV configuration lists: format rules and error positions.

use wsmap_sampler::{ExplicitList, Sampler, SamplerError};

fn rows(list: &ExplicitList) -> Vec<Vec<f64>> {
    let s = Sampler::List(list.clone());
    (0..s.len())
        .map(|i| {
            let mut row = vec![0.0; s.dim()];
            s.fill(i, &mut row);
            row
        })
        .collect()
}

fn csv_error(text: &str, dim: usize) -> (usize, usize, String, String) {
    match ExplicitList::from_csv_str(text, "jobs/configs.csv", dim) {
        Err(SamplerError::Csv {
            path,
            line,
            column,
            value,
            reason,
        }) => {
            assert_eq!(path, "jobs/configs.csv");
            (line, column, value, reason)
        }
        other => panic!("expected a CSV error, got {other:?}"),
    }
}

#[test]
fn header_comments_blank_lines_and_spaces() {
    let text = "\u{feff}# exported by wsmap\n\n q1 , \"q2\",q3\r\n1, 2.5 ,-3e-2\n   \n# mid comment\n4,5,6\n";
    let list = ExplicitList::from_csv_str(text, "c.csv", 3).unwrap();
    assert_eq!(
        list.header(),
        Some(&["q1".to_string(), "q2".into(), "q3".into()][..])
    );
    assert_eq!(list.header_line(), 3);
    assert_eq!(
        rows(&list),
        vec![vec![1.0, 2.5, -0.03], vec![4.0, 5.0, 6.0]]
    );

    let list = ExplicitList::from_csv_str("1,2\n3,4", "c.csv", 2).unwrap();
    assert_eq!(list.header(), None);
    assert_eq!(list.len(), 2);
}

#[test]
fn errors_name_line_column_and_value() {
    let (line, column, value, reason) = csv_error("q1,q2,q3\n1,2,3\n\n4,abc,6\n", 3);
    assert_eq!(
        (line, column, value.as_str(), reason.as_str()),
        (4, 2, "abc", "not a number")
    );

    let (line, column, value, _) = csv_error("# c\n1,2,3\n4,5\n", 3);
    assert_eq!((line, column, value.as_str()), (3, 3, ""));

    let (line, column, value, reason) = csv_error("1,2,3,9\n", 3);
    assert_eq!((line, column, value.as_str()), (1, 4, "9"));
    assert!(reason.contains("expected 3 columns, found 4"), "{reason}");

    let (line, column, _, reason) = csv_error("1,,3\n", 3);
    assert_eq!((line, column, reason.as_str()), (1, 2, "empty field"));

    let (line, column, value, reason) = csv_error("1,2,3\n1,NaN,3\n", 3);
    assert_eq!(
        (line, column, value.as_str(), reason.as_str()),
        (2, 2, "NaN", "not a finite number")
    );

    // A first row mixing names and numbers is a data row with a bad field, not a header.
    let (line, column, value, reason) = csv_error("q1,2,3\n", 3);
    assert_eq!((line, column, value.as_str()), (1, 1, "q1"));
    assert!(reason.contains("header"), "{reason}");

    // The header must have the right width too.
    let (line, column, _, _) = csv_error("q1,q2\n1,2,3\n", 3);
    assert_eq!((line, column), (1, 3));

    let msg = ExplicitList::from_csv_str("1,2\n1,x\n", "jobs/configs.csv", 2)
        .unwrap_err()
        .to_string();
    assert_eq!(
        msg,
        "jobs/configs.csv: line 2, column 2: not a number (value `x`)"
    );
}

#[test]
fn empty_lists_are_refused() {
    for text in ["", "# only a comment\n\n", "q1,q2\n"] {
        let err = ExplicitList::from_csv_str(text, "e.csv", 2).unwrap_err();
        assert!(
            matches!(err, SamplerError::EmptyList { .. }),
            "{text:?}: {err:?}"
        );
        assert!(err.to_string().starts_with("e.csv: no configurations"));
    }
}

#[test]
fn long_values_are_clipped_and_values_bounded() {
    let long = "7".repeat(300_000);
    let msg = ExplicitList::from_csv_str(&format!("1,x{long}\n"), "c.csv", 2)
        .unwrap_err()
        .to_string();
    assert!(
        msg.len() < 600 && msg.contains("300001 bytes in all"),
        "{msg:.1000}"
    );
    let (line, column, _, reason) = csv_error("1,2\n3,1e7\n", 2);
    assert_eq!(
        (line, column, reason.as_str()),
        (2, 2, "outside [-1e6, 1e6]")
    );
}

#[test]
fn invalid_utf8_is_reported_with_its_position() {
    let p = std::env::temp_dir().join(format!("wsmap-sampler-utf8-{}.csv", std::process::id()));
    std::fs::write(&p, b"1,2\n3,\xc3\xa94\xff\n").unwrap();
    let msg = ExplicitList::from_file(&p, 2).unwrap_err().to_string();
    let _ = std::fs::remove_file(&p);
    assert!(
        msg.contains("invalid UTF-8 at line 2, column 5 (byte 9)"),
        "{msg}"
    );
}
