//! Markdown tables: alignment, escaping, errors; number formatting.

use forcefuse::report::{ReportError, format_value, markdown_table};

#[test]
fn numeric_columns_are_right_aligned_on_the_decimal_point() {
    let rows = vec![
        vec!["raw".to_string(), "12.5".into(), "3".into()],
        vec!["observer (fused)".into(), "0.125".into(), "—".into()],
        vec!["low-pass".into(), "-1".into(), "10".into()],
    ];
    let table = markdown_table(&["baseline", "RMS (N)", "delay (ms)"], &rows).unwrap();
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 5);
    // Every line has the same width in characters: columns are padded.
    let widths: Vec<usize> = lines.iter().map(|l| l.chars().count()).collect();
    assert!(widths.iter().all(|&w| w == widths[0]), "{table}");
    // Text column left-aligned, numeric columns right-aligned.
    assert!(lines[1].starts_with("| ---"));
    assert_eq!(lines[1].matches(": |").count(), 2, "{}", lines[1]);
    // Decimal points of the RMS column line up.
    let dot = |line: &str| {
        let cell = line.split('|').nth(2).unwrap();
        let offset: usize = line.split('|').take(2).map(|c| c.chars().count() + 1).sum();
        cell.find('.').map(|p| offset + cell[..p].chars().count())
    };
    assert_eq!(dot(lines[2]), dot(lines[3]));
    // The integer -1 ends where the points are.
    let minus_one_end = lines[4].find("-1").unwrap() + 2;
    assert_eq!(
        Some(lines[4][..minus_one_end].chars().count()),
        dot(lines[2])
    );
}

#[test]
fn text_is_escaped_and_shape_errors_are_typed() {
    let rows = vec![vec!["a|b", "x"]];
    let table = markdown_table(&["k", "v"], &rows).unwrap();
    assert!(table.contains("a\\|b"), "{table}");
    assert!(
        !table.contains("-:"),
        "text-only table has no right-aligned column: {table}"
    );

    let empty: [&str; 0] = [];
    let no_rows: Vec<Vec<&str>> = Vec::new();
    assert_eq!(
        markdown_table(&empty, &no_rows),
        Err(ReportError::NoColumns)
    );
    let ragged = vec![vec!["1", "2"], vec!["3"]];
    assert_eq!(
        markdown_table(&["a", "b"], &ragged),
        Err(ReportError::RowWidth {
            row: 1,
            expected: 2,
            got: 1
        })
    );
    // A header-only table is valid.
    let header_only = markdown_table(&["a"], &no_rows).unwrap();
    assert_eq!(header_only.lines().count(), 2);
}

#[test]
fn values_format_with_fixed_decimals_and_a_dash_when_missing() {
    assert_eq!(format_value(Some(1.23456), 3), "1.235");
    assert_eq!(format_value(Some(-0.0004), 3), "0.000");
    assert_eq!(format_value(Some(-2.5), 1), "-2.5");
    assert_eq!(format_value(None, 2), "—");
    assert_eq!(format_value(Some(f64::NAN), 2), "—");
}
