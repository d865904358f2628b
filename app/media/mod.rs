//! Media: subtitles, video and audio decoding, and recording from a microphone.

pub mod frame_worker;
pub mod record;
pub mod subtitles;
pub mod video;

/// Keeps ALSA's own diagnostics off stderr on this thread. Opening the default sound device
/// on a machine without a sound card (a VM, CI, Xvfb) makes libasound print eight lines of
/// "cannot find card '0'"; cpal then returns an error, which sous reports once in its own
/// words ("no audio output device ...; playing without sound").
pub fn quiet_sound_library() {
    #[cfg(target_os = "linux")]
    {
        unsafe extern "C" fn drop_message(
            _file: *const std::ffi::c_char,
            _line: std::ffi::c_int,
            _function: *const std::ffi::c_char,
            _err: std::ffi::c_int,
            _fmt: *const std::ffi::c_char,
            _args: *mut alsa_sys::__va_list_tag,
        ) {
        }
        // SAFETY: the handler matches libasound's local handler type and reads nothing.
        unsafe {
            alsa_sys::snd_lib_error_set_local(Some(drop_message));
        }
    }
}

pub use video::{
    AudioInfo, AudioReader, Frame, MediaError, Probe, VideoReader, audio, audio_duration,
    audio_stream, frame_at, probe,
};
