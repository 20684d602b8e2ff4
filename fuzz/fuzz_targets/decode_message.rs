//! Fuzz target: the host-side decoder (`Decoder<Message>`) on arbitrary bytes in arbitrary chunks.
#![no_main]

mod common;

use libfuzzer_sys::fuzz_target;
use northfinder::protocol::Message;
use northfinder::protocol::codec::encode_message;

fuzz_target!(|data: &[u8]| common::check::<Message>(data, encode_message));
