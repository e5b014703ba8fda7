# Builds irisd on Debian 12 and runs it from its .deb. The build stage uses
# the project's own install script (compilers and -dev packages); the
# runtime stage gets the irisd package, and apt-get pulls only the runtime
# libraries its Depends name.
FROM debian:12 AS build
WORKDIR /src
COPY . .
RUN bash deploy/install-deps.sh && \
    cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
          -DIRIS_BUILD_TESTS=OFF -DIRIS_BUILD_BENCH=OFF && \
    cmake --build build -j2 && \
    cd build && cpack -G DEB -B /packages

FROM debian:12
COPY --from=build /packages/irisd_*.deb /tmp/
# postinst creates the system user `iris` (group video); no systemd runs
# here, so its systemctl and udevadm steps are skipped.
RUN apt-get update && \
    apt-get install -y --no-install-recommends /tmp/irisd_*.deb && \
    rm -rf /var/lib/apt/lists/* /tmp/irisd_*.deb && \
    install -d -o iris -g iris -m 0750 /var/lib/iris
USER iris
EXPOSE 50051
ENTRYPOINT ["/usr/bin/irisd"]
# Arguments apart, so that a pod's args (deploy/k8s) replace them instead of repeating --config.
CMD ["--config", "/etc/iris/irisd.yaml", "--listen", "0.0.0.0:50051"]
