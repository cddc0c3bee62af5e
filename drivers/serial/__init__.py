"""The serial backend: COBS-stuffed wire frames with a CRC-32C (framing), the transport, and
a pty pair that stands in for a null-modem cable (tests, `nerfoot bench transport`)."""
