"""Kaldi filterbanks with kaldi-native-fbank, set up as AST calls torchaudio's kaldi.fbank
(128 mel bins, 25 ms Hanning window, 10 ms shift, no dither, no energy).

Reads JSON on stdin: {"samples": [..16 kHz mono..], "bins": n}
Writes JSON on stdout: {"frames": [[..n..], ..]}
"""
import json
import sys

import kaldi_native_fbank as knf


def main():
    request = json.load(sys.stdin)
    opts = knf.FbankOptions()
    opts.frame_opts.samp_freq = 16000
    opts.frame_opts.dither = 0.0
    opts.frame_opts.window_type = "hanning"
    opts.frame_opts.frame_shift_ms = 10
    opts.frame_opts.frame_length_ms = 25
    opts.mel_opts.num_bins = request.get("bins", 128)
    opts.use_energy = False
    fbank = knf.OnlineFbank(opts)
    fbank.accept_waveform(16000, request["samples"])
    fbank.input_finished()
    frames = [list(map(float, fbank.get_frame(i))) for i in range(fbank.num_frames_ready)]
    json.dump({"frames": frames}, sys.stdout)


if __name__ == "__main__":
    main()
