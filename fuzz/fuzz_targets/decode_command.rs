//! Fuzz target: the sonde-side decoder (`Decoder<Command>`) on arbitrary bytes in arbitrary chunks.
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;
use northfinder::protocol::Command;
use northfinder::protocol::codec::encode_command;

fuzz_target!(|data: &[u8]| common::check::<Command>(data, encode_command));
