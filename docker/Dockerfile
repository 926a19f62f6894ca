# LLMaterial on Debian 12. Build: docker build -f docker/Dockerfile -t llmaterial .
# The dependency list is docker/install-deps.sh, the same script README.md and .ci/run use.
FROM debian:12 AS build
WORKDIR /src
COPY docker/install-deps.sh docker/install-deps.sh
RUN bash docker/install-deps.sh
COPY . .
RUN cmake -S . -B build -G Ninja -DLLMATERIAL_BUILD_TESTS=OFF -DLLMATERIAL_BUILD_BENCH=OFF \
 && cmake --build build -j"$(nproc)"

FROM debian:12
COPY docker/install-deps.sh /tmp/install-deps.sh
RUN bash /tmp/install-deps.sh --runtime && apt-get install -y -qq --no-install-recommends curl \
 && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/build/server/cli/llmaterial /usr/local/bin/llmaterial
COPY config /usr/share/llmaterial/config
COPY web /usr/share/llmaterial/web
COPY docs/openapi.json /usr/share/llmaterial/web/openapi.json
ENV LLMATERIAL_WEB_DIR=/usr/share/llmaterial/web LLMATERIAL_DATA_DIR=/data
VOLUME /data
EXPOSE 8750
# The token comes from a secret (docker/compose.yaml); off loopback the daemon refuses to start without one.
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s CMD curl -fsS http://127.0.0.1:8750/healthz || exit 1
ENTRYPOINT ["llmaterial"]
CMD ["serve", "--host", "0.0.0.0", "--token-file", "/run/secrets/llmaterial_token", "--demo"]
