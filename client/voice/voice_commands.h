// paintbrush-client's voice: the spoken commands of a recording (file, WAV stream or ALSA
// device) become text commands in ClientOptions.commands, the very ones `--command` adds, and
// what was understood (or not) is confirmed by voice into the speak_out WAV or device.
#pragma once

#include "client/voice/speech_recognizer.h"
#include "client/voice/spoken_feedback.h"
#include "common/status.h"
#include "proto/client_options.pb.h"

namespace paintbrush::client::voice {

// The recogniser and feedback settings of the options, defaults filled in.
RecognizerConfig RecognizerConfigOf(const proto::VoiceOptions& options);
FeedbackConfig FeedbackConfigOf(const proto::VoiceOptions& options);

// The recording voice.recording names, read or captured.
Result<Audio> ReadRecording(const proto::VoiceOptions& options);

// The spoken confirmation of a recognition: "label tree" is confirmed as "tree", a mode as
// "train mode" (SpokenRequest::confirmation), a rejection as "not understood".
Cue ConfirmationCue(const Recognition& recognition);

// When voice.recording is set: recognises its utterances over voice.classes (and the classes
// spoken labels create), appends the accepted ones to options->commands as text,
// reports every utterance on stderr (rejected ones with the reason) and, when voice.speak_out is
// set, writes or plays the confirmations at the times the utterances ended. Errors: the
// recording cannot be read, the models cannot be loaded, a class cannot be pronounced.
Status AddSpokenCommands(proto::ClientOptions* options);

}  // namespace paintbrush::client::voice
