# audio/: sail_audio — file reading + resampling, streaming MFCC, loudness
# normalisation, context assembly, the espeak-ng corpus (docs/audio.md).
sail_library(sail_audio
  SOURCES audio_file.cc resampler.cc mfcc.cc normalizer.cc context.cc corpus.cc
  DEPS sail_util PkgConfig::SNDFILE PkgConfig::SAMPLERATE)
