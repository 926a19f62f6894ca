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
RUN bash /tmp/install-deps.sh --runtime && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/build/server/llmaterial /usr/local/bin/llmaterial
COPY config /usr/share/llmaterial/config
ENTRYPOINT ["llmaterial"]
CMD ["demo"]
