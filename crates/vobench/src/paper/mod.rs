//! The reproduction of Budzan et al. (Sensors 2025): the published numbers, the tables built
//! from sweep records, the figures, the keypoint overlays and the report.

pub mod figures;
pub mod overlay;
pub mod published;
pub mod report;
pub mod report_html;
pub mod resolved;
pub mod tables;
