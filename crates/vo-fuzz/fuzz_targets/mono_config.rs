//! `MonoConfig` JSON: parsing and validation never panic; an accepted config serialises and parses
//! back to an equal, still valid config, and a rejected one names a key path.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vo_config::{from_json_str, MonoConfig};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match from_json_str::<MonoConfig>(text, "config.json") {
        Ok(config) => {
            let json = serde_json::to_string(&config).expect("a config serialises");
            let back = from_json_str::<MonoConfig>(&json, "written.json")
                .expect("a written config parses and validates");
            assert_eq!(back, config);
        }
        Err(e) => assert!(e.path.starts_with("config.json"), "{e}"),
    }
});
