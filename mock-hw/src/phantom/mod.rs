//! The silicone tissue phantom and the Nano17 transducer model (issue 5).
