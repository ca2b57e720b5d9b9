use super::cells::*;
use super::html::*;
use crate::input::Table;

#[test]
fn text_is_escaped() {
    assert_eq!(
        esc("<a href=\"x\">'&'</a>"),
        "&lt;a href=&quot;x&quot;&gt;&#39;&amp;&#39;&lt;/a&gt;"
    );
    assert_eq!(inline("a `<b>` c"), "a <code>&lt;b&gt;</code> c");
}

#[test]
fn numbers_are_shown_and_read_back() {
    for raw in [
        "0",
        "12",
        "-3",
        "2097152",
        "1234567.891",
        "0.012345",
        "3.14159",
        "271.828",
        "0.0000123",
        "-45.678",
    ] {
        let (shown, number) = show_cell(raw);
        assert!(number, "{raw}");
        let x: f64 = raw.parse().unwrap();
        let back = parse_shown(&shown).unwrap();
        assert!(
            (back - x).abs() <= 5e-4 * x.abs() + 0.5 * (x.abs() >= 1e4) as u8 as f64,
            "{raw} → {shown} → {back}"
        );
    }
    assert_eq!(show_cell("2097152").0, "2\u{202f}097\u{202f}152");
    assert_eq!(show_cell("").0, "–");
    assert_eq!(show_cell("NaN").0, "–");
    assert!(parse_shown("–").unwrap().is_nan());
    assert_eq!(show_cell("treelet"), ("treelet".to_string(), false));
}

#[test]
fn urls_are_relative_and_encoded() {
    let d = tempfile::tempdir().unwrap();
    let base = d.path().join("res");
    std::fs::create_dir_all(base.join("a b")).unwrap();
    std::fs::create_dir_all(d.path().join("figs")).unwrap();
    std::fs::write(base.join("a b/x#1.png"), b"x").unwrap();
    std::fs::write(d.path().join("figs/y.png"), b"y").unwrap();
    let base = base.canonicalize().unwrap();
    let u = relative_url(&base, &base.join("a b/x#1.png")).unwrap();
    assert_eq!(u, "a%20b/x%231.png");
    assert_eq!(decode_url(&u), "a b/x#1.png");
    let u = relative_url(&base, &d.path().join("figs/y.png")).unwrap();
    assert_eq!(u, "../figs/y.png");
    assert!(relative_url(&base, &base.join("missing.png")).is_none());
}

#[test]
fn markdown_tables_become_html_side_by_side() {
    let md = "# Title `x`\n\nOurs: a <b> & c.\n\n## Ours: rm\n\n| h | v |\n|---|---|\n| 9 | 1.5 |\n\n## Paper: LLNL\n\n| h |\n|---|\n| 9 |\n";
    let h = markdown(md);
    assert!(h.contains("<h3>Title <code>x</code></h3>"), "{h}");
    assert!(h.contains("<p>Ours: a &lt;b&gt; &amp; c.</p>"), "{h}");
    assert!(
        h.contains("<div class=\"md\"><div class=\"part\"><h4>Ours: rm</h4>"),
        "{h}"
    );
    assert!(h.contains("<th>h</th><th>v</th>"), "{h}");
    assert!(h.contains("<td class=\"n\">1.5</td>"), "{h}");
    assert!(
        h.contains("</div><div class=\"part\"><h4>Paper: LLNL</h4>"),
        "{h}"
    );
    assert!(!h.contains("---"), "{h}");
    // Every element opened is closed.
    assert_eq!(
        h.matches("<div").count(),
        h.matches("</div>").count(),
        "{h}"
    );
}

#[test]
fn svg_gets_a_view_box_and_no_script() {
    let s = inline_svg(
        "<?xml version=\"1.0\"?>\n<svg width=\"10\" height=\"20\" xmlns=\"x\"><script>alert(1)</script></svg>\n",
    );
    assert!(
        s.starts_with("<svg width=\"10\" height=\"20\" xmlns=\"x\" viewBox=\"0 0 10 20\">"),
        "{s}"
    );
    assert!(!s.contains("<script"), "{s}");
}

#[test]
fn wide_csv_files_are_split_with_their_key_columns() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("t.csv");
    let header: Vec<String> = std::iter::once("structure".to_string())
        .chain((0..12).map(|i| format!("c{i}")))
        .collect();
    let row: Vec<String> = std::iter::once("k<d>".to_string())
        .chain((0..12).map(|i| format!("{}.5", i)))
        .collect();
    std::fs::write(&p, format!("{}\n{}\n", header.join(","), row.join(","))).unwrap();
    let t = Table::read(&p).unwrap();
    let h = csv_tables(&t, "x/t.csv", 10, Some("tab"));
    assert_eq!(h.matches("<table").count(), 2, "{h}");
    assert!(
        h.contains("id=\"tab\"") && h.contains("id=\"tab-2\""),
        "{h}"
    );
    assert!(h.contains("data-columns=\"structure,c10,c11\""), "{h}");
    assert_eq!(h.matches("<td>k&lt;d&gt;</td>").count(), 2, "{h}");
    assert!(
        h.contains("<td class=\"n\" title=\"11.5\">11.50</td>"),
        "{h}"
    );
}
