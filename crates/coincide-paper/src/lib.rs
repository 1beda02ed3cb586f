//! The report reproduced from its own model (`coincide_engine`'s model): Table 2-1,
//! the data behind Figures 5 to 10 and 12, and the report's claims beside what the model
//! gives, and the Markdown page that sets them side by side. Everything here is pure
//! computation; writing files and plots is the CLI's.
#![warn(unreachable_pub)]

mod claims;
mod figures;
mod report;
mod table;

pub use claims::{claims, Claim, Verdict};
pub use figures::{figures, Figure, Series};
pub use report::{printed_um, report_markdown};
pub use table::{matches_printed, table, Table, TableParams, TableRow, REPORT_TABLE_2_1_UM};
