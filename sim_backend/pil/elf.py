# Sources: ST RM0390 (STM32F446 reference manual: RCC, GPIO, TIM, bxCAN, SPI, IWDG chapters),
# ST DS10693 and ES0298 (errata), ARM ARMv7-M Architecture Reference Manual (exceptions, NVIC,
# SysTick), Analog Devices AD5754R data sheet; docs/firmware-pil.md lists what is unverified
"""The board image as the linker wrote it: the loadable segments of a 32-bit little-endian ARM ELF
(their physical addresses: .data's initial values sit in flash, where the start-up copies them
from) and the symbol table. Written from the ELF specification (System V ABI, "ELF header",
"Program header", "Symbol table"); no third-party ELF library is needed for this much."""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

PT_LOAD = 1
SHT_SYMTAB = 2


@dataclass
class Image:
    entry: int
    segments: list = field(default_factory=list)  # (physical address, bytes)
    symbols: dict = field(default_factory=dict)  # name -> (value, size)


# source: System V ABI, "ELF Header" (e_ident, e_machine, e_entry, e_phoff, e_shoff)
def load(path) -> Image:
    data = open(path, "rb").read()
    # System V gABI, "ELF Header", e_ident: ELFMAG, EI_CLASS = ELFCLASS32, EI_DATA = ELFDATA2LSB
    # (https://refspecs.linuxfoundation.org/elf/gabi4+/ch4.eheader.html)
    if data[:4] != b"\x7fELF" or data[4] != 1 or data[5] != 1:
        raise ValueError(f"{path}: not a 32-bit little-endian ELF")
    (_, machine, _, entry, phoff, shoff, _, _, phentsize, phnum, shentsize,
     shnum, _) = struct.unpack_from("<HHIIIIIHHHHHH", data, 16)
    if machine != 40:  # EM_ARM: ARM IHI 0044 (ELF for the Arm Architecture), "ELF Header"
        raise ValueError(f"{path}: not an ARM image (e_machine {machine})")
    img = Image(entry)
    # System V gABI, "Program Header": PT_LOAD segments at p_paddr (the image's load address in
    # flash, where the board's boot copies from: ST RM0390, "Boot configuration")
    for i in range(phnum):
        ptype, off, _vaddr, paddr, filesz, _memsz, _flags, _align = struct.unpack_from(
            "<IIIIIIII", data, phoff + i * phentsize)
        if ptype == PT_LOAD and filesz:
            img.segments.append((paddr, data[off:off + filesz]))
    # System V gABI, "Sections" and "Symbol Table": Elf32_Shdr, SHT_SYMTAB, sh_link -> its strtab
    sections = [struct.unpack_from("<IIIIIIIIII", data, shoff + i * shentsize)
                for i in range(shnum)]
    for sh in sections:
        if sh[1] != SHT_SYMTAB:
            continue
        strtab = sections[sh[6]]
        names = data[strtab[4]:strtab[4] + strtab[5]]
        for k in range(sh[5] // 16):
            name, value, size, _info, _other, _shndx = struct.unpack_from(
                "<IIIBBH", data, sh[4] + 16 * k)
            if name:
                img.symbols[names[name:names.index(b"\0", name)].decode()] = (value, size)
    return img
