//! Reading a results folder: the experiments' CSV tables, their JSON files (provenance,
//! parameters, the paper's numbers) and the images they wrote. Every failure is an
//! [`InputError`] naming the file (and, for a missing one, the experiment that writes it).

use std::path::{Path, PathBuf};

use serde_json::Value;

/// A result file that is missing or cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error("{}: missing (written by `isoaccel experiment {experiment}`)", file.display())]
    Missing {
        file: PathBuf,
        experiment: &'static str,
    },
    #[error("{}: {message}", file.display())]
    Bad { file: PathBuf, message: String },
}

impl InputError {
    pub fn bad(file: &Path, message: impl Into<String>) -> InputError {
        InputError::Bad {
            file: file.to_path_buf(),
            message: message.into(),
        }
    }
}

/// One experiment's folder in the results folder.
#[derive(Clone, Debug)]
pub struct Experiment {
    /// The experiment's name, as `isoaccel experiment NAME` takes it and its folder is named.
    pub name: &'static str,
    pub dir: PathBuf,
}

impl Experiment {
    pub fn new(results: &Path, name: &'static str) -> Experiment {
        Experiment {
            name,
            dir: results.join(name),
        }
    }

    /// `DIR/file`, or [`InputError::Missing`] naming this experiment.
    pub fn file(&self, file: &str) -> Result<PathBuf, InputError> {
        let p = self.dir.join(file);
        if p.is_file() {
            Ok(p)
        } else {
            Err(InputError::Missing {
                file: p,
                experiment: self.name,
            })
        }
    }

    pub fn table(&self, file: &str) -> Result<Table, InputError> {
        Table::read(&self.file(file)?)
    }

    /// `DIR/NAME.json`: provenance and parameters.
    pub fn meta(&self) -> Result<Meta, InputError> {
        let path = self.file(&format!("{}.json", self.name))?;
        Meta::read(&path)
    }

    pub fn image(&self, file: &str) -> Result<image::RgbImage, InputError> {
        let p = self.file(file)?;
        image::open(&p)
            .map(|i| i.to_rgb8())
            .map_err(|e| InputError::bad(&p, format!("not a readable image: {e}")))
    }
}

/// A CSV table with a header, its cells as text.
#[derive(Clone, Debug)]
pub struct Table {
    pub file: PathBuf,
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Table {
    pub fn read(path: &Path) -> Result<Table, InputError> {
        let mut r = csv::ReaderBuilder::new()
            .has_headers(true)
            .from_path(path)
            .map_err(|e| InputError::bad(path, format!("cannot read: {e}")))?;
        let header: Vec<String> = r
            .headers()
            .map_err(|e| InputError::bad(path, format!("no CSV header: {e}")))?
            .iter()
            .map(str::to_string)
            .collect();
        let mut rows = Vec::new();
        for (n, rec) in r.records().enumerate() {
            let rec = rec.map_err(|e| InputError::bad(path, format!("row {}: {e}", n + 1)))?;
            rows.push(rec.iter().map(str::to_string).collect());
        }
        Ok(Table {
            file: path.to_path_buf(),
            header,
            rows,
        })
    }

    fn column(&self, name: &str) -> Result<usize, InputError> {
        self.header.iter().position(|h| h == name).ok_or_else(|| {
            InputError::bad(
                &self.file,
                format!("no column `{name}` (an older or newer results folder?)"),
            )
        })
    }

    /// The column `name` as text.
    pub fn strings(&self, name: &str) -> Result<Vec<String>, InputError> {
        let c = self.column(name)?;
        Ok(self.rows.iter().map(|r| r[c].clone()).collect())
    }

    /// The columns `names` as numbers, each as [`Table::numbers`] reads it.
    pub fn number_columns(&self, names: &[&str]) -> Result<Vec<Vec<f64>>, InputError> {
        names.iter().map(|c| self.numbers(c)).collect()
    }

    /// The column `name` as numbers; an empty cell or `NaN` is NaN.
    pub fn numbers(&self, name: &str) -> Result<Vec<f64>, InputError> {
        let c = self.column(name)?;
        self.rows
            .iter()
            .enumerate()
            .map(|(n, r)| {
                let s = r[c].trim();
                if s.is_empty() {
                    return Ok(f64::NAN);
                }
                s.parse::<f64>().map_err(|_| {
                    InputError::bad(
                        &self.file,
                        format!("row {}, column `{name}`: `{s}` is not a number", n + 1),
                    )
                })
            })
            .collect()
    }

    /// The rows where column `name` equals `value`.
    pub fn filter(&self, name: &str, value: &str) -> Result<Table, InputError> {
        let c = self.column(name)?;
        Ok(Table {
            file: self.file.clone(),
            header: self.header.clone(),
            rows: self
                .rows
                .iter()
                .filter(|r| r[c] == value)
                .cloned()
                .collect(),
        })
    }

    /// The distinct values of column `name`, in the order they first appear.
    pub fn distinct(&self, name: &str) -> Result<Vec<String>, InputError> {
        let mut out: Vec<String> = Vec::new();
        for v in self.strings(name)? {
            if !out.contains(&v) {
                out.push(v);
            }
        }
        Ok(out)
    }

    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }
}

/// What a JSON result file says about its run.
#[derive(Clone, Debug)]
pub struct Meta {
    pub file: PathBuf,
    pub json: Value,
    pub cpu: String,
    pub cores: u64,
    pub date: String,
    pub size: u64,
    pub quick: bool,
    pub image: (u64, u64),
    pub git: String,
}

impl Meta {
    pub fn read(path: &Path) -> Result<Meta, InputError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| InputError::bad(path, format!("cannot read: {e}")))?;
        let json: Value = serde_json::from_str(&text)
            .map_err(|e| InputError::bad(path, format!("not JSON: {e}")))?;
        let p = &json["provenance"];
        let a = &json["parameters"];
        if !p.is_object() || !a.is_object() {
            return Err(InputError::bad(
                path,
                "no `provenance` or `parameters` object (not an experiment's JSON file?)",
            ));
        }
        let text = |v: &Value| v.as_str().unwrap_or("?").to_string();
        Ok(Meta {
            file: path.to_path_buf(),
            cpu: text(&p["cpu"]),
            cores: p["cores"].as_u64().unwrap_or(0),
            date: text(&p["date"]),
            git: text(&p["git_revision"]).chars().take(10).collect(),
            size: a["size"].as_u64().unwrap_or(0),
            quick: a["quick"].as_bool().unwrap_or(false),
            image: (
                a["image"][0].as_u64().unwrap_or(0),
                a["image"][1].as_u64().unwrap_or(0),
            ),
            json,
        })
    }

    /// `rm 64³` (the MRI volume has its own size).
    pub fn data_label(&self, data: &str) -> String {
        if data == "mri" {
            "mri".to_string()
        } else {
            format!("{data} {}³", self.size)
        }
    }

    /// The machine and run line under every title.
    pub fn machine(&self) -> String {
        format!(
            "{}, {} cores · {} · git {}{}",
            self.cpu,
            self.cores,
            self.date,
            self.git,
            if self.quick { " · --quick" } else { "" }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_tables_name_the_file_the_row_and_the_column() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("t.csv");
        std::fs::write(&p, "a,b\n1,x\n2,\n").unwrap();
        let t = Table::read(&p).unwrap();
        let e = t.numbers("b").unwrap_err().to_string();
        assert!(
            e.contains("t.csv") && e.contains("row 1") && e.contains("`x`"),
            "{e}"
        );
        let e = t.numbers("c").unwrap_err().to_string();
        assert!(e.contains("no column `c`"), "{e}");
        assert_eq!(t.numbers("a").unwrap(), [1.0, 2.0]);
        // Rows of different lengths.
        std::fs::write(&p, "a,b\n1\n").unwrap();
        let e = Table::read(&p).unwrap_err().to_string();
        assert!(e.contains("t.csv") && e.contains("row 1"), "{e}");
    }

    #[test]
    fn a_missing_file_names_its_experiment() {
        let d = tempfile::tempdir().unwrap();
        let e = Experiment::new(d.path(), "memory").table("memory.csv");
        let msg = e.unwrap_err().to_string();
        assert!(
            msg.contains("memory/memory.csv")
                && msg.contains("written by `isoaccel experiment memory`"),
            "{msg}"
        );
        let bad = d.path().join("x.json");
        std::fs::write(&bad, "{}").unwrap();
        let msg = Meta::read(&bad).unwrap_err().to_string();
        assert!(
            msg.contains("x.json") && msg.contains("provenance"),
            "{msg}"
        );
    }
}
