# Builds and runs irisd on Debian 12. The build stage uses the project's own
# install script, so the image has exactly what a fresh machine gets.
FROM debian:12 AS build
WORKDIR /src
COPY . .
RUN bash deploy/install-deps.sh && \
    cmake -S . -B build -G Ninja -DIRIS_BUILD_TESTS=OFF -DIRIS_BUILD_BENCH=OFF && \
    cmake --build build -j2 && \
    cmake --install build --prefix /opt/iris

FROM debian:12
COPY --from=build /src/deploy/install-deps.sh /tmp/install-deps.sh
# Runtime libraries come with the -dev packages; simplest is the same set.
RUN bash /tmp/install-deps.sh && rm /tmp/install-deps.sh && \
    useradd --system --groups video iris && mkdir -p /var/lib/iris && chown iris /var/lib/iris
COPY --from=build /opt/iris /opt/iris
COPY deploy/irisd.yaml /etc/iris/irisd.yaml
USER iris
EXPOSE 50051
ENTRYPOINT ["/opt/iris/bin/irisd", "--config", "/etc/iris/irisd.yaml", "--listen", "0.0.0.0:50051"]
