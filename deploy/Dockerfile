# ptsil-server and ptsil-client in a container: built on Debian 12 with the same
# deploy/install-deps.sh the test suite uses, shipped as the two binaries and the shared
# libraries they link, run as an unprivileged user.
#   docker build -f deploy/Dockerfile -t ptsil .
#   docker run -p 50051:50051 -v ptsil-store:/var/lib/ptsil/store ptsil
# The default command serves the shared store /var/lib/ptsil/store on 0.0.0.0:50051 for a
# balancer in front (deploy/k8s/); add --auth-tokens FILE (and TLS at the balancer) before
# exposing it beyond a private network.

FROM debian:12 AS build
WORKDIR /src
# The install script first, so that its layer is reused while only the sources change.
COPY deploy/install-deps.sh deploy/install-deps.sh
COPY client/web/package.json client/web/package-lock.json client/web/
RUN bash deploy/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY . .
RUN cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DPTSIL_BUILD_TESTS=OFF -DPTSIL_BUILD_BENCH=OFF \
 && cmake --build build -j "$(nproc)" --target ptsil-server ptsil-client \
 && strip build/server/ptsil-server build/client/ptsil-client
# The binaries and every shared library they load (ldd), at their own paths, under /runtime.
RUN mkdir -p /runtime/usr/local/bin \
 && cp build/server/ptsil-server build/client/ptsil-client /runtime/usr/local/bin/ \
 && for b in /runtime/usr/local/bin/*; do ldd "$b"; done \
    | awk '/=> \// { print $3 } /^\t\/lib/ { print $1 }' | sort -u \
    | xargs -I{} cp --parents -L {} /runtime

FROM debian:12-slim AS runtime
COPY --from=build /runtime/ /
RUN ldconfig \
 && useradd --system --uid 10001 --user-group --home-dir /var/lib/ptsil --shell /usr/sbin/nologin ptsil \
 && mkdir -p /var/lib/ptsil/store && chown -R 10001:10001 /var/lib/ptsil && chmod 700 /var/lib/ptsil/store
USER 10001:10001
WORKDIR /var/lib/ptsil
EXPOSE 50051
VOLUME ["/var/lib/ptsil/store"]
# grpc.health.v1.Health/Check of the whole server: SERVING once it listens, NOT_SERVING while it
# drains (health needs no token).
HEALTHCHECK --interval=10s --timeout=5s --start-period=30s --retries=3 \
  CMD ["ptsil-client", "--server", "127.0.0.1:50051", "health", "--timeout", "4"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["ptsil-server"]
CMD ["--listen", "0.0.0.0:50051", "--insecure", "--no-demo", "--store", "/var/lib/ptsil/store"]
