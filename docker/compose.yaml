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
