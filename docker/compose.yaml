# docker compose -f docker/compose.yaml run --rm llmaterial demo
services:
  llmaterial:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: llmaterial
    volumes:
      - ./data:/data
