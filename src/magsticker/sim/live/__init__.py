"""Simulated hardware on real transports: virtual serial devices on pseudo-terminals
(the chip model, or our firmware on a register-level MLX90393 emulator) and a franky-sim
server that speaks the libfranka protocol."""
