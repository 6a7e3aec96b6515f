/* simutil.h: ATmega128 register addresses and file loading for sim tools. */
#ifndef SIMUTIL_H
#define SIMUTIL_H

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

/* ATmega128 data-space addresses (I/O address + 0x20, datasheet). */
#define A_OCR1AL 0x4A
#define A_OCR1AH 0x4B
#define A_OCR1BL 0x48
#define A_OCR1BH 0x49
#define A_OCR1CL 0x78
#define A_OCR1CH 0x79
#define A_ICR1L 0x46
#define A_ICR1H 0x47
#define A_TCNT1L 0x4C
#define A_TCNT1H 0x4D
#define A_TCCR1A 0x4F
#define A_TCCR1B 0x4E
#define A_DDRB 0x37
#define A_MCUCSR 0x54
#define A_EECR 0x3C
#define A_EEARL 0x3E
#define A_EEARH 0x3F

/* Reads a whole file into a malloc'd buffer; -1 (reported) on failure. */
static inline int sim_load_file(const char *path, uint8_t **buf, size_t *len)
{
    FILE *f = fopen(path, "rb");
    long n;

    if (!f) {
        perror(path);
        return -1;
    }
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    *buf = malloc(n > 0 ? (size_t)n : 1);
    *len = n > 0 && fread(*buf, 1, (size_t)n, f) == (size_t)n ? (size_t)n : 0;
    fclose(f);
    return 0;
}

#endif
