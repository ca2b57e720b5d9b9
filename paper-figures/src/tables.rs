//! Markdown tables: ours beside the paper's (Tables 1 and 2).

use crate::draw::fmt_num;
use crate::input::{InputError, Meta, Table};

fn row(cells: &[String]) -> String {
    format!("| {} |\n", cells.join(" | "))
}

fn rule(n: usize) -> String {
    format!("|{}\n", "---|".repeat(n))
}

/// A table's header: the row of its column names and the rule under it.
fn header(names: &[&str]) -> String {
    let cells: Vec<String> = names.iter().map(|n| n.to_string()).collect();
    row(&cells) + &rule(names.len())
}

/// A section of tables: its `## title` line and the header of its table.
fn section(title: &str, names: &[&str]) -> String {
    format!("## {title}\n\n") + &header(names)
}

fn mb(v: f64) -> String {
    if v.is_finite() {
        format!("{:.2}", v / 1e6)
    } else {
        "–".into()
    }
}

fn num(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "–".into()
    }
}

/// Our rows of the treelet-height experiment for one data set.
pub fn treelet_height(data: &str, t: &Table) -> Result<String, InputError> {
    let cols = [
        "height",
        "preprocess_seconds",
        "disk_bytes",
        "disk_over_raw",
        "working_set_bytes",
        "loading_seconds",
        "predicted_hdd_2007_seconds",
        "rays_per_second",
        "fps",
    ];
    let v: Vec<Vec<f64>> = t.number_columns(&cols)?;
    let mut s = section(
        &format!("Ours: {data}"),
        &[
            "height",
            "pre-process s",
            "disk MB",
            "disk ÷ raw",
            "working set MB",
            "loading s (cold)",
            "loading s (hdd-2007 replay)",
            "rays/s",
            "fps",
        ],
    );
    // Rows of values (every column has a value per row).
    let mut by_row = vec![Vec::new(); v[0].len()];
    for col in &v {
        for (r, x) in by_row.iter_mut().zip(col) {
            r.push(*x);
        }
    }
    for r in &by_row {
        let x = |c: usize| r[c];
        s.push_str(&row(&[
            num(x(0), 0),
            num(x(1), 3),
            mb(x(2)),
            num(x(3), 2),
            mb(x(4)),
            num(x(5), 3),
            num(x(6), 3),
            fmt_num(x(7)),
            num(x(8), 1),
        ]));
    }
    s.push('\n');
    Ok(s)
}

/// The paper's Table 1 (rows: height, pre-process h, disk GB, working set GB, loading min, fps).
pub fn paper_table_1(data: &str, rows: &[[f64; 6]]) -> String {
    let mut s = section(
        &format!("Paper: {data}"),
        &[
            "height",
            "pre-process h",
            "disk GB",
            "working set GB",
            "loading min",
            "fps",
        ],
    );
    for r in rows {
        s.push_str(&row(&[
            num(r[0], 0),
            num(r[1], 0),
            num(r[2], 0),
            num(r[3], 1),
            num(r[4], 0),
            num(r[5], 1),
        ]));
    }
    s
}

/// The overall experiment's rows and the paper's Table 2.
pub fn overall(m: &Meta, t: &Table) -> Result<String, InputError> {
    let data = t.strings("data")?;
    let view = t.strings("view")?;
    let st = t.strings("structure")?;
    let cols = [
        "loading_seconds",
        "working_set_bytes",
        "fps_lq",
        "fps_hq",
        "rays_per_second_lq",
    ];
    let v: Vec<Vec<f64>> = t.number_columns(&cols)?;
    let mut s = format!(
        "# Overall (paper Table 2)\n\nOurs: {}, {}×{} (`{}`). The paper: LLNL \
         2048×2048×1920 and its Attractor; machine and volumes differ, so read side by side.\n\n",
        m.machine(),
        m.image.0,
        m.image.1,
        m.file.display()
    );
    s.push_str(&section(
        "Ours",
        &[
            "scene",
            "structure",
            "loading s",
            "working set MB",
            "fps LQ",
            "fps HQ",
            "LQ rays/s",
        ],
    ));
    // Grouped by scene, in the order the scenes first appear; structures in their order.
    let mut order: Vec<usize> = (0..t.rows.len()).collect();
    let first = |i: usize| {
        (0..t.rows.len())
            .find(|&j| data[j] == data[i] && view[j] == view[i])
            .unwrap_or(i)
    };
    order.sort_by_key(|&i| first(i));
    for i in order {
        s.push_str(&row(&[
            format!("{} {}", m.data_label(&data[i]), view[i]),
            st[i].clone(),
            num(v[0][i], 3),
            mb(v[1][i]),
            num(v[2][i], 1),
            num(v[3][i], 1),
            fmt_num(v[4][i]),
        ]));
    }
    let paper = &m.json["paper_table_2"];
    let rows = paper["rows"]
        .as_array()
        .ok_or_else(|| InputError::bad(&m.file, "no `paper_table_2.rows`"))?;
    s.push('\n');
    s.push_str(&section(
        &format!(
            "Paper ({})",
            paper["machine"].as_str().unwrap_or("its machine")
        ),
        &[
            "scene",
            "iso",
            "loading min",
            "working set GB",
            "fps LQ",
            "fps HQ",
        ],
    ));
    for r in rows {
        let f = |k: &str, d: usize| num(r[k].as_f64().unwrap_or(f64::NAN), d);
        s.push_str(&row(&[
            r["scene"].as_str().unwrap_or("?").to_string(),
            f("iso", 0),
            f("loading_minutes", 0),
            f("working_set_gb", 1),
            f("fps_lq", 1),
            f("fps_hq", 1),
        ]));
    }
    Ok(s)
}
