# server/: the glue and the programs, one target per role, each with its own include root, so the
# arrows are enforced by the build:
#   pipeline (dsp + rag, no Boost) ← llm (Beast clients) ← sim ← daemon (Asio/Beast) ← cli (+ main)
#   pipeline ← ingest (Asio: DCA1000 UDP, serial CLI, replay, emulators) ← daemon, cli
# pipeline never sees llm: a reasoner and an embedder are handed to it (docs/architecture.md).
add_subdirectory(pipeline)
add_subdirectory(llm)
add_subdirectory(sim)
add_subdirectory(ingest)
add_subdirectory(daemon)
add_subdirectory(cli)
