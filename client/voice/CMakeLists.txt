# client/voice/: spoken commands (PocketSphinx) and spoken feedback (espeak-ng) on the glasses,
# with WAV and ALSA audio. Gives text commands, which client/commands.h parses; includes nothing
# from client/ itself, so that paintbrush-client can use it without a folder cycle.
find_package(PkgConfig REQUIRED)
pkg_check_modules(POCKETSPHINX REQUIRED pocketsphinx)
# Debian's pocketsphinx.pc names /usr/include/sphinxbase, which its packages do not install, so
# the imported target CMake would make from it is refused: only the folders that exist are used.
set(paintbrush_pocketsphinx_includes "")
foreach(dir IN LISTS POCKETSPHINX_INCLUDE_DIRS)
  if(EXISTS "${dir}")
    list(APPEND paintbrush_pocketsphinx_includes "${dir}")
  endif()
endforeach()
add_library(paintbrush_pocketsphinx INTERFACE)
target_include_directories(paintbrush_pocketsphinx SYSTEM INTERFACE
  ${paintbrush_pocketsphinx_includes})
target_link_libraries(paintbrush_pocketsphinx INTERFACE ${POCKETSPHINX_LINK_LIBRARIES})
pkg_check_modules(ESPEAK_NG REQUIRED IMPORTED_TARGET espeak-ng)
pkg_check_modules(ALSA REQUIRED IMPORTED_TARGET alsa)

paintbrush_client_module(voice
  SOURCES
    alsa_device.cc
    audio.cc
    command_grammar.cc
    glasses_cues.cc
    speech_recognizer.cc
    speech_synthesizer.cc
    spoken_feedback.cc
    voice_commands.cc
    wav_io.cc
  DEPS paintbrush::common paintbrush::proto paintbrush_pocketsphinx PkgConfig::ESPEAK_NG PkgConfig::ALSA)
