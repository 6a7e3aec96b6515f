"""The trajectory table: a plan packed for the firmware, and back.

layout.py is generated from shared/trajectory_format/layout.toml by
layoutgen.py; codec.py encodes and decodes tables, pack.py turns a plan
into one, expect.py predicts the firmware's pulses bit for bit, elf.py reads
symbols from the firmware ELF.
"""
