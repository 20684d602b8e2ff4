//! Shared oracle of the decoder fuzz targets: chunking invariance, counters, bounded memory.

use northfinder::protocol::codec::{Decode, DecodeError, Decoder, MAX_FRAME_LEN};

/// Decodes `bytes` pushed in chunks of the given sizes (cycled), checking memory after each
/// push.
fn decode_in_chunks<F: Decode>(
    bytes: &[u8],
    sizes: &[u8],
) -> (Vec<Result<F, DecodeError>>, Decoder<F>) {
    let mut decoder = Decoder::<F>::new();
    let mut results = Vec::new();
    let mut rest = bytes;
    let mut i = 0;
    while !rest.is_empty() {
        let size = sizes.get(i % sizes.len().max(1)).map_or(rest.len(), |&s| usize::from(s) + 1);
        let (chunk, tail) = rest.split_at(size.min(rest.len()));
        decoder.push_and_drain(chunk, |r| results.push(r));
        assert!(decoder.buffered_len() < MAX_FRAME_LEN, "buffered {}", decoder.buffered_len());
        rest = tail;
        i += 1;
    }
    (results, decoder)
}

/// The fuzz input: first byte = number of chunk sizes, then the sizes, then the stream.
pub fn check<F: Decode + PartialEq + std::fmt::Debug>(
    data: &[u8],
    re_encode: impl Fn(&F, &mut Vec<u8>),
) {
    let Some((&n, rest)) = data.split_first() else { return };
    let (sizes, stream) = rest.split_at(usize::from(n % 16).min(rest.len()));

    let (whole, whole_decoder) = decode_in_chunks::<F>(stream, &[]);
    let (chunked, chunked_decoder) = decode_in_chunks::<F>(stream, sizes);
    assert_eq!(whole, chunked, "chunking changed the results");
    let stats = whole_decoder.stats();
    assert_eq!(stats, chunked_decoder.stats());
    assert_eq!(whole.len() as u64, stats.frames + stats.rejected_lines());

    // The body parser on its own: random bytes rarely carry a valid CRC-16, so feed the
    // stream to it directly as well, to reach every sentence's field parsing.
    let body_frame = F::decode_body(stream).ok();

    // Every decoded frame re-encodes to a valid frame within the length limit.
    for frame in whole.iter().filter_map(|r| r.as_ref().ok()).chain(body_frame.as_ref()) {
        let mut wire = Vec::new();
        re_encode(frame, &mut wire);
        assert!(wire.len() <= MAX_FRAME_LEN, "re-encoded to {} bytes", wire.len());
        let (again, _) = decode_in_chunks::<F>(&wire, &[]);
        assert!(matches!(again[..], [Ok(_)]), "re-encoded frame does not decode: {again:?}");
    }
}
