"""The wire layer: key expressions, versioned messages, codec, settings and zenoh helpers."""
