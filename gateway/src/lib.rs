//! The haptic gateway: maps gesture commands of every robot onto goals in the
//! two-territory shared workspace and serves the HTTP API.
//!
//! Not built yet: see issue 4. The crate exists so the workspace layout is
//! final from the start.
