/* QEMU's mps2-an500 (AN500 FPGA image, Cortex-M7): ZBT SSRAM1 at 0 holds the code ("flash"),
   ZBT SSRAM2&3 at 0x20000000 the data. Both are 4 MiB on the emulated board; the sizes the
   firmware actually needs are measured from the ELF and the painted stack (docs/embedded.md). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
