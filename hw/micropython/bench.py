# Decoding speed of the device script, plain (rjdevice) against viper (rjfast):
#   micropython bench.py DIR QOI_FILE NPIX LINK_FILE REPEATS
# QOI_FILE is one qoi565 stream of NPIX pixels; LINK_FILE a link byte stream (SYNC, RECTs,
# EOF) for a 160x128 panel.  Prints, for each version, the decoded panel bytes per second
# of qoi_stream and the link bytes per second of Device.feed (the SPI bus a null sink).
import sys
import time

sys.path.insert(0, sys.argv[1])
import rjdevice  # noqa: E402
import rjfast  # noqa: E402

qoi = open(sys.argv[2], "rb").read()
npix = int(sys.argv[3])
link = open(sys.argv[4], "rb").read()
repeats = int(sys.argv[5])


def sink(data):
    pass


def rate(fn, nbytes):
    t0 = time.ticks_us()
    for _ in range(repeats):
        fn()
    dt = time.ticks_diff(time.ticks_us(), t0)
    return nbytes * repeats * 1e6 / max(1, dt)


for name, mod in (("plain", rjdevice), ("viper", rjfast)):
    assert mod.qoi_check(qoi, npix) == 0
    decode = rate(lambda: mod.qoi_stream(qoi, sink), 2 * npix)

    def feed():
        dev = mod.Device((160, 128, 0x60, 0, 0, 1024, 8, 3), lambda c: None, sink, sink, 1)
        dev.feed(link)
        assert dev.frames_done == 1
    # the boot's panel clear is included; it is the same for both and small beside the frame
    fed = rate(feed, len(link))
    print("%s decode_bytes_per_s %d link_bytes_per_s %d" % (name, decode, fed))
