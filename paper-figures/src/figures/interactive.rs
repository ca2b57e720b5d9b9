//! The interactive experiment's plot, per session: frames per second and the image error
//! against the final image of each frame's view over session time, one line per structure
//! (`interactive/frames.csv`): who stays interactive while loading.

use anyhow::Result;

use super::{each, line, plot, structure_legend, Ctx, Panel};
use crate::draw::{Line, Mark, Written};
use crate::input::InputError;

/// Two panels side by side.
const PAIR: super::Layout = ((1500, 560), (1, 2));

/// fps and RMSE over session time, per session (interactive: frames.csv).
pub fn interactive(ctx: &Ctx) -> Result<Vec<Written>> {
    let (_, frames, m) = ctx.open("interactive", "frames.csv")?;
    each(&frames, "session", |session, f| {
        let structures = f.distinct("structure")?;
        let data = f.distinct("data")?.join(", ");
        let lines = |col: &str| -> Result<Vec<Line>, InputError> {
            structures
                .iter()
                .map(|s| {
                    let l = line(&f, s, ("time_s", col), |v| v)?;
                    Ok(Line {
                        mark: Mark::Line,
                        ..l
                    })
                })
                .collect()
        };
        let (fps, rmse) = (lines("fps")?, lines("rmse")?);
        let panels = [
            Panel::lines("frames per second", "session time, s", "fps", &fps),
            Panel::lines(
                "RMSE against the final image of the frame's view",
                "session time, s",
                "RMSE (8-bit units)",
                &rmse,
            ),
        ];
        let title = format!(
            "Interactive session `{session}` from a cold cache — {} {}³",
            data, m.size
        );
        let name = format!("interactive-{}", super::slug(session));
        let entries = structure_legend(&structures, Mark::Line);
        plot(ctx, &m, &name, PAIR, &title, &entries, &panels)
    })
}
