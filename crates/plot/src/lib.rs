//! PNG line charts for SIL reports and ground plots (std).
