# Audio front end tests (docs/audio.md). audio_test needs espeak-ng (corpus,
# loudness); the CLI and reference tests run the sailctl binary, the reference
# test also /usr/bin/python3 with numpy (scripts/mfcc_ref.py).
sail_test(audio_test
  SOURCES mfcc_test.cc resampler_test.cc audio_file_test.cc normalizer_test.cc
          context_test.cc corpus_test.cc
  DEPS sail_audio)
sail_test(audio_cli_test SOURCES features_cli_test.cc DEPS sail_audio)
add_dependencies(audio_cli_test sailctl)
sail_test(audio_mfcc_reference_test SOURCES mfcc_reference_test.cc DEPS sail_audio)
add_dependencies(audio_mfcc_reference_test sailctl)
