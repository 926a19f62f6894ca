# The daemon with an Ollama service wired to it.
#   echo "$(head -c 24 /dev/urandom | base64)" > docker/llmaterial_token   # once
#   docker compose -f docker/compose.yaml up --build
#   docker compose -f docker/compose.yaml exec ollama ollama pull deepseek-r1:14b
# Then: curl -H "Authorization: Bearer $(cat docker/llmaterial_token)" http://127.0.0.1:8750/healthz
services:
  llmaterial:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["serve", "--host", "0.0.0.0", "--token-file", "/run/secrets/llmaterial_token", "--demo",
              "--llm", "ollama", "--ollama-url", "http://ollama:11434", "--model", "deepseek-r1:14b"]
    ports: ["127.0.0.1:8750:8750"]
    volumes: ["llmaterial-data:/data"]
    secrets: [llmaterial_token]
    # Live DCA1000 sources (docs/live.md): the host's network, so the daemon owns 192.168.33.30
    # and receives the card's datagrams, and NET_ADMIN, so its 32 MiB receive buffer is granted
    # (net.core.rmem_max cannot be raised per container); the radar's CLI port passed through.
    # network_mode: host
    # cap_add: [NET_ADMIN]
    # devices: ["/dev/ttyACM0:/dev/ttyACM0"]
    depends_on: [ollama]
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8750/healthz"]
      interval: 30s
      timeout: 5s
      start_period: 60s
  ollama:
    image: ollama/ollama
    volumes: ["ollama-models:/root/.ollama"]
volumes:
  llmaterial-data:
  ollama-models:
secrets:
  llmaterial_token:
    file: ./llmaterial_token
